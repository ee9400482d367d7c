"""anat.linearize: the sampled closed loop linearised, against independent
references (finite differences of the dynamics and the law through the
Python API, numpy's eigenvalues) and against simulation (the case found by
hand: no armature, 1 kHz)."""

from __future__ import annotations

import numpy as np
import pytest

import anat

KP = [100.0, 35.0, 20.0, 25.0, 20.0]
KD = [100.0, 1.85, 2.0, 4.0, 4.0]
Q = np.array([0.01, 0.45, 0.3, 0.6, 0.35])
V = np.array([0.02, -0.3, 0.2, 0.25, -0.4])
A = np.array([0.1, 0.5, -0.8, 0.3, 0.6])


def no_armature() -> anat.Model:
    # The embedded URDF alone: URDF cannot express the drives' armature.
    return anat.Model.from_urdf_string(anat.anat_urdf(), lock={"joint6": 0.0, "joint7": 0.0})


def test_continuous_jacobian_is_the_derivative_of_the_closed_loop() -> None:
    m = anat.Model.anat()
    ctl = anat.HierarchicalController(m, KP, KD)
    # Viscous friction only in the plant (`f` below models that much).
    r = anat.linearize(m, ctl, preset="ideal", coulomb=False, q_d=Q, v_d=V, a_d=A)
    assert r["continuous"].shape == (1, 10, 10)

    def f(x: np.ndarray) -> np.ndarray:
        q, v = x[:5], x[5:]
        tau = ctl.torque(q, v, Q, V, A)
        return np.concatenate([v, m.aba(q, v, tau - m.damping * v)])

    x0 = np.concatenate([Q, V])
    fd = np.empty((10, 10))
    for j in range(10):
        h = 1e-6 * (1 + abs(x0[j]))
        e = np.zeros(10)
        e[j] = h
        fd[:, j] = (f(x0 + e) - f(x0 - e)) / (2 * h)
    err = np.max(np.abs(r["continuous"][0] - fd)) / np.max(np.abs(fd))
    assert err < 1e-7, err
    # The law's Jacobian: ∂τ/∂q̇ of eq. (24) has −Kd on its diagonal (Kd S) plus
    # the friction and C terms of joint i's own row.
    assert r["law_dv"].shape == (1, 5, 5)
    assert np.all(np.diag(r["law_dv"][0]) < 0)


def test_spectra_agree_with_numpy() -> None:
    r = anat.linearize(controller="slotine_li", preset="realistic", q_d=np.stack([Q, Q + 0.05]),
                       v_d=np.stack([V, -V]), a_d=np.stack([A, A]))
    assert r["state"] == ["q", "v", "q_prev", "v_filt"]
    assert r["transition"].shape == (2, 20, 20)
    for k in range(2):
        want = np.sort_complex(np.linalg.eigvals(r["transition"][k]))
        got = np.sort_complex(r["eigenvalues"][k])
        assert np.max(np.abs(got - want)) < 1e-8
        assert abs(r["spectral_radius"][k] - np.max(np.abs(want))) < 1e-10
        poles = np.sort_complex(np.linalg.eigvals(r["continuous"][k]))
        assert np.max(np.abs(np.sort_complex(r["poles"][k]) - poles)) < 1e-8 * np.max(np.abs(poles))


def test_no_armature_at_one_kilohertz_is_unstable_and_the_simulation_says_so() -> None:
    # Along the paper's rectangle, ideal sensing, 1 kHz: with the drives'
    # armature every point is stable and the loop tracks; without it every
    # point is unstable and the simulated loop leaves the trajectory.
    # The plant without its smooth Coulomb friction: at rest (t = 0) its slope
    # F_c / v_eps is a 2000 N·s/m damper on the lift, not what this is about.
    with_arm = anat.linearize(anat.Model.anat(), "hierarchical", preset="ideal", coulomb=False, every=400)
    assert with_arm["t"] is not None and len(with_arm["t"]) == 41
    assert np.all(with_arm["spectral_radius"] < 1)
    assert np.max(np.abs(with_arm["poles"])) < 300
    without = anat.linearize(no_armature(), "hierarchical", preset="ideal", coulomb=False, every=400,
                             kp=KP, kd=KD)
    assert np.all(without["spectral_radius"] > 1)
    assert np.max(np.abs(without["poles"])) > 2000
    good = anat.simulate(anat.Model.anat(), "hierarchical", preset="ideal", duration=1.0)
    assert good.metrics["ws_max"] < 1e-3
    try:
        bad = anat.simulate(no_armature(), "hierarchical", preset="ideal", duration=1.0, kp=KP, kd=KD)
        grew = bad.metrics["ws_max"] > 1e-2
    except ValueError as e:  # the plant state diverged to NaN
        grew = "diverged" in str(e)
    assert grew


def test_bad_input_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="shape"):
        anat.linearize(q_d=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="rows"):
        anat.linearize(q_d=np.zeros((3, 5)), v_d=np.zeros((2, 5)))
    with pytest.raises(ValueError, match="not finite"):
        anat.linearize(q_d=[np.nan, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="unknown option"):
        anat.linearize(q_d=Q, saturate=True)
    with pytest.raises(ValueError, match="every"):
        anat.linearize(every=0)
