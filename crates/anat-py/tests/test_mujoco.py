"""The closed loop on an independent simulator: MuJoCo's plant (compiled from
``anat_urdf()`` by MuJoCo's URDF importer), driven at 1 kHz (zero-order hold) by
``ctl.torque`` along the desired trajectory of ``anat.simulate(preset="ideal")``.

Agreement bound (also in README.md): the tool paths of the two plants differ by
at most 1e-9 m at every control period, and their RMS tracking errors by at
most 1e-6 relative. Measured: ~4e-16 m (both controllers) — the two RK4 plants
agree to rounding."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import anat  # noqa: E402
import mujoco_plant as mp  # noqa: E402
from conftest import close  # noqa: E402

X_BOUND = 1e-9  # m
RMS_REL_BOUND = 1e-6


@pytest.fixture(scope="module")
def model() -> anat.Model:
    return anat.Model.anat()


def test_conversion_keeps_the_inertias(model: anat.Model, rng: np.random.Generator) -> None:
    """MuJoCo's mass matrix (mj_fullM) and bias forces equal anat's."""
    mj, d = mp.build(model)
    assert mj.nv == 5
    assert np.array_equal(mj.dof_damping, model.damping)
    lim = model.position_limits
    for _ in range(10):
        q = rng.uniform(lim[0], lim[1])
        v = rng.standard_normal(5)
        assert close(mp.mass_matrix(mj, d, q), model.mass_matrix(q))
        assert close(mp.bias(mj, d, q, v), model.rnea(q, v, np.zeros(5)))


def rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(e * e)))


@pytest.mark.parametrize("controller", ["hierarchical", "pd_gravity"])
def test_closed_loop_agrees(model: anat.Model, controller: str) -> None:
    q0 = np.array([0.0, 0.4, 0.5, 0.5, 0.4]) + [0.005, 0.02, -0.02, 0.01, -0.01]  # start off the path
    ref = anat.simulate(controller=controller, preset="ideal", q0=q0, check_plan=False, laps=2)
    kp, kd = ref.info["kp"], ref.info["kd"]
    ctl = {"hierarchical": anat.HierarchicalController, "pd_gravity": anat.PdGravityController}[controller](model, kp, kd)
    out = mp.closed_loop(model, ctl, ref)
    e_mj = np.linalg.norm(out["x"] - ref.x_d, axis=1)
    e_anat = np.linalg.norm(ref.x - ref.x_d, axis=1)
    dev = float(np.max(np.linalg.norm(out["x"] - ref.x, axis=1)))
    print(f"{controller}: RMS |x - x_d| MuJoCo {rms(e_mj):.6e} m, anat {rms(e_anat):.6e} m; "
          f"max |x_mj - x_anat| {dev:.3e} m")
    assert dev <= X_BOUND
    assert abs(rms(e_mj) - rms(e_anat)) <= RMS_REL_BOUND * rms(e_anat)
    assert abs(rms(e_anat) - ref.metrics["ws_rms"]) <= 1e-12
    # After the start-up transient (it starts 7 mm off the path) the tracking
    # itself is good on both plants: within the Rust ideal-plant bound (50 µm;
    # measured 12.7 µm, left by the start at rest, where the plants' Coulomb
    # friction holds the joints and the compensation on q̇_d = 0 does not act).
    # PD + gravity has no friction term: the lift's 2 N against Kp1 = 100 N/m
    # leaves up to 20 mm (measured 15 mm).
    late = ref.t > 1.0
    print(f"  after 1 s: max |x - x_d| MuJoCo {e_mj[late].max():.3e} m, anat {e_anat[late].max():.3e} m")
    assert e_mj[late].max() < (5e-5 if controller == "hierarchical" else 2e-2)
