"""Models, controllers and simulation results pickle and unpickle equal, and
compute the same numbers after the round trip, here and in other processes."""

from __future__ import annotations

import copy
import multiprocessing as mp
import pickle

import numpy as np
import pytest

import anat
from conftest import Case


def test_model_round_trip(case: Case, rng: np.random.Generator) -> None:
    m = case.model
    m2 = pickle.loads(pickle.dumps(m))
    assert m2 == m and m2 is not m
    assert (m2.name, m2.tip, m2.joint_names, m2.joint_types) == (m.name, m.tip, m.joint_names, m.joint_types)
    for attr in ("gravity", "damping", "armature", "coulomb", "position_limits", "velocity_limits",
                 "effort_limits"):
        assert np.array_equal(getattr(m2, attr), getattr(m, attr)), attr
    q, v, a, _ = case.random_state(rng)
    for f, args in (("rnea", (q, v, a)), ("mass_matrix", (q,)), ("jacobian", (q,)),
                    ("forward_dynamics", (q, v, a)), ("regressor", (q, v, a))):
        assert np.array_equal(getattr(m2, f)(*args), getattr(m, f)(*args)), f
    assert np.array_equal(m2.parameters(), m.parameters())


def test_model_inequality() -> None:
    m = anat.Model.anat()
    assert m != anat.Model.anat(q6=0.1)
    assert m != m.with_gravity([0.0, 0.0, -9.8])
    assert m == anat.Model.anat()
    assert m != "anat"
    assert pickle.loads(pickle.dumps(m.with_gravity([1.0, 2.0, 3.0]))) == m.with_gravity([1.0, 2.0, 3.0])


def test_bad_state_is_refused() -> None:
    st = anat.Model.anat()._state()
    with pytest.raises(ValueError, match="version 99"):
        anat.Model._from_state((99,) + tuple(st[1:]))
    bodies = list(st[2])
    b = list(bodies[0])
    b[6] = -1.0  # negative mass: the core validates the bodies again
    bodies[0] = tuple(b)
    with pytest.raises(ValueError):
        anat.Model._from_state((st[0], st[1], bodies) + tuple(st[3:]))


KP, KD = [100, 35, 20, 25, 20], [100, 1.85, 2, 4, 4]


@pytest.mark.parametrize("make", [
    lambda m: anat.HierarchicalController(m, KP, KD),
    lambda m: anat.HierarchicalController(m, KP, KD, robust_k=[1.0] * 5, robust_phi=[0.05] * 5),
    lambda m: anat.PdGravityController(m, KP, KD),
    lambda m: anat.ComputedTorqueController(m, [400.0] * 5, [40.0] * 5),
    lambda m: anat.SlotineLiController(m, KP, KD),
])
def test_controller_round_trip(make) -> None:
    m = anat.Model.anat(q6=0.2)
    c = make(m)
    c2 = pickle.loads(pickle.dumps(c))
    assert type(c2) is type(c) and c2 == c and c2.name == c.name
    assert np.array_equal(c2.kp, c.kp) and np.array_equal(c2.kd, c.kd)
    rng = np.random.default_rng(2)
    x = [rng.standard_normal((5, 5)) for _ in range(5)]
    assert np.array_equal(c2.torque(*x), c.torque(*x))
    assert c != anat.PdGravityController(anat.Model.anat(), KP, KD) or c.name == "pd_gravity"
    assert copy.deepcopy(c) == c


def test_result_round_trip(ideal_run: anat.SimulationResult) -> None:
    r2 = pickle.loads(pickle.dumps(ideal_run))
    assert r2 == ideal_run and r2 is not ideal_run
    assert np.array_equal(r2.q, ideal_run.q) and r2.metrics["ws_rms"] == ideal_run.metrics["ws_rms"]
    r3 = pickle.loads(pickle.dumps(ideal_run))
    r3.tau = r3.tau.copy()
    r3.tau[5, 0] += 1e-12
    assert r3 != ideal_run


def _child(args):
    model, ctl, q = args
    return model.rnea(q, q, q), ctl.torque(q, q, q, q, q), anat.simulate(model, ctl, preset="ideal", duration=0.05)


def test_multiprocessing() -> None:
    """A spawned process (a fresh interpreter) gets the pickled model and
    controller and computes what this one does."""
    m = anat.Model.anat(q6=0.1, q7=-0.2)
    ctl = anat.HierarchicalController(m, KP, KD)
    q = np.random.default_rng(4).standard_normal((50, 5)) * 0.3
    with mp.get_context("spawn").Pool(1) as pool:
        tau, u, res = pool.map(_child, [(m, ctl, q)])[0]
    assert np.array_equal(tau, m.rnea(q, q, q))
    assert np.array_equal(u, ctl.torque(q, q, q, q, q))
    assert res == anat.simulate(m, ctl, preset="ideal", duration=0.05)
