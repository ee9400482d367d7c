"""Batched calls: stacked states (K, n) give the stacked results, equal bit for
bit to the loop of single calls (the single calls are checked against
Pinocchio in test_dynamics.py), on one thread and split over threads; bad rows
raise naming the row (from 0, numpy's index) and the joint (from 1)."""

from __future__ import annotations

import threading
from typing import Any, Callable

import numpy as np
import pytest

import anat
from conftest import Case

# method name -> number of state arguments (q, v, a/tau/w ...)
METHODS = {
    "rnea": 3, "modified_rnea": 4, "mass_matrix": 1, "crba": 1, "coriolis_matrix": 2,
    "gravity_torque": 1, "forward_dynamics": 3, "aba": 3, "tip_pose": 1, "tip_position": 1,
    "jacobian": 1, "regressor": 3, "rnea_derivatives": 3, "forward_dynamics_derivatives": 3,
}


def states(case: Case, rng: np.random.Generator, k: int, nargs: int) -> list[np.ndarray]:
    rows = [case.random_state(rng) for _ in range(k)]
    return [np.array([r[i] for r in rows]) for i in range(nargs)]


def loop(f: Callable[..., Any], args: list[np.ndarray]) -> Any:
    """The loop of single calls, stacked like a batch result."""
    out = [f(*[a[i] for a in args]) for i in range(len(args[0]))]
    if isinstance(out[0], tuple):
        return tuple(np.stack([o[j] for o in out]) for j in range(len(out[0])))
    return np.stack(out)


def same(a: Any, b: Any) -> None:
    if isinstance(b, tuple):
        assert isinstance(a, tuple) and len(a) == len(b)
        for x, y in zip(a, b):
            same(x, y)
        return
    assert a.shape == b.shape and a.dtype == np.float64
    assert np.array_equal(a, b), np.max(np.abs(a - b))  # bit for bit (no NaN here)


@pytest.mark.parametrize("method", sorted(METHODS))
def test_batch_equals_loop(case: Case, rng: np.random.Generator, method: str) -> None:
    f = getattr(case.model, method)
    args = states(case, rng, 9, METHODS[method])
    want = loop(f, args)
    same(f(*args), want)
    same(f(*args, threads=1), want)
    # Rows as a list of lists, and a non-contiguous float32 view, convert too.
    same(f(*[a.tolist() for a in args]), want)
    # A 1-D argument beside stacked ones is used for every row.
    if len(args) > 1:
        fixed = [args[0]] + [a[0] for a in args[1:]]
        rep = [args[0]] + [np.repeat(a[:1], len(a), axis=0) for a in args[1:]]
        same(f(*fixed), loop(f, rep))


@pytest.mark.parametrize("method", ["rnea", "mass_matrix", "rnea_derivatives", "jacobian"])
def test_threaded_batch_equals_loop(rng: np.random.Generator, method: str) -> None:
    """Above the threshold (1024 rows per thread) the batch is split: 2500
    rows on 2 and 3 threads are the same numbers as the loop."""
    from conftest import make_case

    case = make_case("panda")
    f = getattr(case.model, method)
    args = states(case, rng, 2500, METHODS[method])
    want = loop(f, args)
    for t in (1, 2, 3):
        same(f(*args, threads=t), want)


def test_strided_and_other_dtypes(case: Case, rng: np.random.Generator) -> None:
    q, v, a = states(case, rng, 8, 3)
    want = loop(case.model.rnea, [q, v, a])
    wide = np.zeros((8, 2 * case.model.dof))
    wide[:, ::2] = q  # a strided view
    same(case.model.rnea(wide[:, ::2], v, a), want)
    q32 = q.astype(np.float32)
    same(case.model.rnea(q32, v, a), loop(case.model.rnea, [q32.astype(np.float64), v, a]))


def test_empty_batch() -> None:
    m = anat.Model.anat()
    assert m.rnea(np.zeros((0, 5)), np.zeros((0, 5)), np.zeros((0, 5))).shape == (0, 5)
    assert m.mass_matrix(np.zeros((0, 5))).shape == (0, 5, 5)


CTL = [
    lambda m: anat.HierarchicalController(m, [100, 35, 20, 25, 20], [100, 1.85, 2, 4, 4]),
    lambda m: anat.HierarchicalController(m, [100, 35, 20, 25, 20], [100, 1.85, 2, 4, 4],
                                          robust_k=[1.0] * 5, robust_phi=[0.05] * 5),
    lambda m: anat.PdGravityController(m, [100, 35, 20, 25, 20], [10, 1.85, 2, 4, 4]),
    lambda m: anat.ComputedTorqueController(m, [400.0] * 5, [40.0] * 5),
    lambda m: anat.SlotineLiController(m, [100, 35, 20, 25, 20], [10, 1.85, 2, 4, 4]),
]


@pytest.mark.parametrize("make", CTL)
def test_controller_batch_equals_loop(make: Callable[[anat.Model], anat.Controller]) -> None:
    from conftest import make_case

    case = make_case("anat")
    ctl = make(case.model)
    rng = np.random.default_rng(5)
    for k in (7, 2100):  # one thread, then split over two
        args = states(case, rng, k, 4) + [rng.standard_normal((k, 5))]
        want = loop(ctl.torque, args)
        same(ctl.torque(*args), want)
        same(ctl.torque(*args, threads=2), want)
        d = ctl.update(*args, threads=2)
        singles = [ctl.update(*[a[i] for a in args]) for i in range(k)]
        for key in ("tau", "equivalent", "switching", "sliding"):
            same(d[key], np.stack([s[key] for s in singles]))


def test_bad_rows_are_named() -> None:
    m = anat.Model.anat()
    q = np.zeros((6, 5))
    q[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"`q`\[3, 1\] is not finite \(NaN\): row 3, joint 2"):
        m.rnea(q, np.zeros(5), np.zeros(5))
    # The first bad row wins, also when the batch is split over threads.
    big = np.zeros((4000, 5))
    big[3900, 4] = np.inf
    big[2500, 0] = -np.inf
    with pytest.raises(ValueError, match=r"`tau`\[2500, 0\] is not finite \(-inf\): row 2500, joint 1"):
        m.forward_dynamics(np.zeros((4000, 5)), np.zeros(5), big, threads=2)
    with pytest.raises(ValueError, match=r"`q`\[2\] \(row 2\) has length 4, expected 5"):
        m.gravity_torque([[0.0] * 5, [0.0] * 5, [0.0] * 4])
    with pytest.raises(ValueError, match=r"`q` has shape \(3, 4\): each row must have 5 entries"):
        m.gravity_torque(np.zeros((3, 4)))
    with pytest.raises(ValueError, match=r"`q` has 3 rows, `v` has 2"):
        m.coriolis_matrix(np.zeros((3, 5)), np.zeros((2, 5)))
    with pytest.raises(ValueError, match=r"`v`\[2\] is not finite \(NaN\): joint 3"):
        m.rnea(np.zeros((2, 5)), [0, 0, np.nan, 0, 0], np.zeros(5))
    with pytest.raises(ValueError, match="`threads` must be >= 1"):
        m.rnea(np.zeros(5), np.zeros(5), np.zeros(5), threads=0)
    with pytest.raises(TypeError, match=r"`q\[1\]` must be a sequence of floats"):
        m.gravity_torque([[0.0] * 5, "abcde"])
    ctl = CTL[0](m)
    with pytest.raises(ValueError, match=r"`a_d`\[1, 4\] is not finite \(NaN\): row 1, joint 5"):
        bad = np.zeros((2, 5))
        bad[1, 4] = np.nan
        ctl.torque(np.zeros((2, 5)), np.zeros((2, 5)), np.zeros((2, 5)), np.zeros((2, 5)), bad)


def test_row_errors_of_the_kernel() -> None:
    """A row the core refuses is named: a massless chain has a singular mass matrix."""
    urdf = """<robot name="r"><link name="base"/><link name="l1"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
      <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""
    m = anat.Model.from_urdf_string(urdf)
    with pytest.raises(ValueError, match=r"^row 0: the mass matrix is singular: joint 1 'j1' moves no inertia"):
        m.forward_dynamics(np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((3, 1)))
    with pytest.raises(ValueError, match=r"^the mass matrix is singular: joint 1 'j1' .* 0e0 kg·m²"):
        m.forward_dynamics([0.0], [0.0], [0.0])


def test_batch_releases_the_gil() -> None:
    """While a large batch runs in another thread, the main thread keeps
    running Python: a call that held the GIL would stop this loop."""
    m = anat.Model.anat()
    q = np.random.default_rng(1).standard_normal((400_000, 5))
    done = threading.Event()
    counts = []

    def work() -> None:
        m.rnea_derivatives(q, q, q, threads=1)
        done.set()

    t = threading.Thread(target=work)
    t.start()
    n = 0
    while not done.is_set():
        n += 1
    t.join()
    counts.append(n)
    assert counts[0] > 10_000, counts


def test_concurrent_calls_on_one_model() -> None:
    """Python threads may share a model: each call gets its own scratch buffers."""
    m = anat.Model.anat()
    rng = np.random.default_rng(3)
    qs = [rng.standard_normal((3000, 5)) for _ in range(4)]
    want = [m.mass_matrix(q, threads=1) for q in qs]
    got: list[Any] = [None] * 4

    def work(i: int) -> None:
        got[i] = m.mass_matrix(qs[i], threads=1)

    ts = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for g, w in zip(got, want):
        same(g, w)
