"""anat.simulate: the result's arrays and metrics, options, controller objects,
other models, determinism, and that it releases the GIL."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import anat
from conftest import URDF_DIR

FIELDS = ["t", "q", "v", "q_d", "v_d", "a_d", "tau", "sliding", "x", "x_d"]


def test_result_layout(ideal_run: anat.SimulationResult) -> None:
    r = ideal_run
    k = len(r.t)
    assert k == r.metrics["steps"] == 16001  # 2 laps x 4 edges x 2 s at 1 kHz, final sample included
    assert r.info["laps"] == 2
    for f in FIELDS:
        a = getattr(r, f)
        assert isinstance(a, np.ndarray) and a.dtype == np.float64
        assert a.shape == ((k,) if f == "t" else (k, 3) if f.startswith("x") else (k, 5)), f
        assert np.all(np.isfinite(a))
    assert np.allclose(np.diff(r.t), 1e-3)
    assert r.info["controller"] == "hierarchical" and r.info["preset"] == "ideal"
    assert r.info["joint_names"] == [f"joint{i}" for i in range(1, 6)]
    assert np.array_equal(r.info["kp"], [100, 35, 20, 25, 20])
    assert set(r.metrics) == {"steps", "ws_rms", "ws_max", "ik_max_error", "joint_rms", "joint_max", "peak_tau", "tau_tv"}
    assert set(r.plan or {}) == {"ik_max_error", "sigma_min", "velocity_ratio", "torque_ratio"}
    assert "ws_rms" in repr(r)


def test_metrics_match_the_arrays(ideal_run: anat.SimulationResult) -> None:
    r = ideal_run
    e = r.workspace_error
    assert np.isclose(r.metrics["ws_rms"], np.sqrt(np.mean(e**2)), rtol=1e-12)
    assert np.isclose(r.metrics["ws_max"], e.max(), rtol=1e-15)
    assert np.allclose(r.metrics["joint_max"], np.abs(r.joint_error).max(axis=0), rtol=1e-15)
    assert np.allclose(r.metrics["peak_tau"], np.abs(r.tau).max(axis=0), rtol=1e-15)


def test_records_are_consistent(ideal_run: anat.SimulationResult) -> None:
    """x is the direct kinematics of q; tau is the controller's torque at each record."""
    r = ideal_run
    m = anat.Model.anat()
    ctl = anat.HierarchicalController(m, r.info["kp"], r.info["kd"])
    for k in (0, 1234, 4000, 8000, 16000):
        assert np.allclose(m.tip_position(r.q[k]), r.x[k], atol=1e-14)
        assert np.allclose(ctl.torque(r.q[k], r.v[k], r.q_d[k], r.v_d[k], r.a_d[k]), r.tau[k], rtol=1e-12, atol=1e-12)


def test_ideal_tracking_is_tight(ideal_run: anat.SimulationResult) -> None:
    assert ideal_run.metrics["ws_max"] < 1e-5  # 10 µm on the ideal plant
    # The rectangle: 0.10 m x 0.08 m, back where it started.
    xd = ideal_run.x_d
    assert np.allclose(xd[0], xd[-1], atol=1e-12)
    assert np.isclose(np.ptp(xd[:, 0]), 0.10, atol=1e-9)


@pytest.mark.parametrize("name", ["pd_gravity", "computed_torque", "slotine_li", "hierarchical_robust"])
def test_named_controllers(name: str) -> None:
    r = anat.simulate(controller=name, preset="ideal")
    assert r.info["controller"] == name
    # PD + gravity has no friction term: on the ideal plant (the model, its
    # friction included) the lift's 2 N against Kp1 = 100 N/m leaves up to
    # 20 mm (measured 15.9 mm); the model-based laws stay under 5 µm.
    assert r.metrics["ws_max"] < (2e-2 if name == "pd_gravity" else 5e-6)


def test_controller_object_and_model_mismatch() -> None:
    m = anat.Model.anat()
    ctl = anat.HierarchicalController(m, [100, 35, 20, 25, 20], [100, 1.85, 2, 4, 4])
    a = anat.simulate(controller=ctl, preset="ideal")
    b = anat.simulate(controller="hierarchical", preset="ideal")
    assert np.array_equal(a.q, b.q)
    # A heavier plant than the controller's model (mismatch) tracks worse.
    c = anat.simulate(controller=ctl, preset="ideal", mismatch=0.3)
    assert c.metrics["ws_rms"] > 2 * a.metrics["ws_rms"]


def test_presets_and_determinism() -> None:
    a = anat.simulate(preset="realistic", seed=7)
    b = anat.simulate(preset="realistic", seed=7)
    c = anat.simulate(preset="realistic", seed=8)
    assert np.array_equal(a.q, b.q) and not np.array_equal(a.q, c.q)
    assert a.info["counts_per_rev"] == 40000.0 and a.info["coulomb"] is True
    d = anat.simulate(preset="realistic", counts_per_rev=0, counts_per_m=0, velocity_cutoff_hz=0,
                      coulomb=True, saturate=False, torque_noise=0.0)
    e = anat.simulate(preset="ideal")
    assert d.info["counts_per_rev"] is None
    assert np.array_equal(d.q, e.q)


def test_laps_and_waypoints() -> None:
    r = anat.simulate(preset="ideal", laps=1)
    assert len(r.t) == 8001 and r.info["laps"] == 1
    x0 = anat.Model.anat().tip_position([0.0, 0.4, 0.5, 0.5, 0.4])
    pts = np.array([x0, x0 + [-0.05, 0.0, 0.0], x0 + [-0.05, -0.05, 0.02]])
    w = anat.simulate(trajectory=pts, durations=[1.0, 1.5], preset="ideal")
    assert len(w.t) == 2501 and w.info["trajectory"] == "waypoints"
    assert np.allclose(w.x_d[-1], pts[-1], atol=1e-12)
    assert w.metrics["ws_max"] < 1e-4
    with pytest.raises(ValueError, match="cannot be repeated"):
        anat.simulate(trajectory=pts, laps=2)
    closed = anat.simulate(trajectory=np.vstack([pts, pts[:1]]), edge_time=1.0, laps=2, preset="ideal")
    assert len(closed.t) == 6001
    # The CLI's shapes, from the rest tool position: a line lap is there and back (2 x 2 s).
    line = anat.simulate(trajectory="line", preset="ideal", laps=1)
    assert len(line.t) == 4001 and np.allclose(line.x_d[2000], x0 + [-0.10, 0.0, 0.0], atol=1e-12)
    # A closed waypoint path repeats like the CLI's: 2 laps unless told.
    assert anat.simulate(trajectory=np.vstack([pts, pts[:1]]), edge_time=1.0, preset="ideal",
                         duration=0.5).info["laps"] == 1


def test_computed_torque_takes_wn_not_kp() -> None:
    with pytest.raises(ValueError, match="critically damped at `wn`"):
        anat.simulate(controller="computed_torque", kp=[1.0] * 5, kd=[1.0] * 5)
    with pytest.raises(ValueError, match="`wn` applies to the computed_torque"):
        anat.simulate(controller="hierarchical", wn=10.0)


def test_other_model_ur5() -> None:
    """Any URDF: the UR5 along a waypoint line (computed torque at wn = 20 rad/s: per-joint
    accelerations, independent of the small wrist inertias), start found by IK."""
    ur5 = anat.Model.from_urdf(URDF_DIR / "ur5.urdf", tip="tool0")
    q_rest = np.array([0.0, -1.2, 1.5, -1.9, -1.5, 0.0])
    x0 = ur5.tip_position(q_rest)
    r = anat.simulate(model=ur5, controller="computed_torque", trajectory=[x0, x0 + [0.0, 0.1, 0.05]],
                      edge_time=2.0, preset="ideal", wn=20.0, q_rest=q_rest)
    assert r.q.shape == (2001, 6)
    assert r.metrics["ws_max"] < 1e-3


def test_simulate_releases_the_gil() -> None:
    """While one simulate runs in a thread, this thread keeps running Python."""
    done = threading.Event()
    out: list[anat.SimulationResult] = []

    def work() -> None:
        out.append(anat.simulate(preset="realistic"))
        done.set()

    th = threading.Thread(target=work)
    spins = 0
    th.start()
    t0 = time.perf_counter()
    while not done.is_set():
        spins += 1
    elapsed = time.perf_counter() - t0
    th.join()
    assert out and out[0].metrics["steps"] == 16001
    # Holding the GIL for the whole run would allow only a handful of spins.
    assert spins > 10_000, (spins, elapsed)


def test_simulate_many_matches_serial() -> None:
    runs = [dict(controller=c, preset="realistic", seed=s) for c in ("hierarchical", "slotine_li") for s in (1, 2)]
    par = anat.simulate_many(runs, max_workers=4)
    for kw, r in zip(runs, par):
        assert np.array_equal(r.q, anat.simulate(**kw).q)


def test_plot(tmp_path, ideal_run: anat.SimulationResult) -> None:
    pytest.importorskip("matplotlib")
    figs = ideal_run.plot(str(tmp_path), prefix="ideal_")
    assert set(figs) == {"joints", "joint_errors", "workspace", "torques"}
    for name in figs:
        p = tmp_path / f"ideal_{name}.png"
        assert p.stat().st_size > 10_000


def test_one_model_and_controller_shared_by_threads() -> None:
    """Model and controller methods keep the GIL (they are microseconds long), so
    one object used from several threads at once gives the same answers."""
    from concurrent.futures import ThreadPoolExecutor

    m = anat.Model.anat()
    ctl = anat.HierarchicalController(m, [100, 35, 20, 25, 20], [100, 1.85, 2, 4, 4])
    rng = np.random.default_rng(3)
    qs = rng.uniform(-1, 1, (200, 5))
    ref_b = [m.mass_matrix(q) for q in qs]
    ref_t = [ctl.torque(q, q, q * 0.9, q, q) for q in qs]

    def work(_: int) -> bool:
        ok = True
        for q, b, t in zip(qs, ref_b, ref_t):
            ok &= np.array_equal(m.mass_matrix(q), b)
            ok &= np.array_equal(ctl.torque(q, q, q * 0.9, q, q), t)
        return ok

    with ThreadPoolExecutor(max_workers=4) as pool:
        assert all(pool.map(work, range(8)))
