"""Controllers against their formulas recomputed in Python from the Model's
mass_matrix, coriolis_matrix and gravity_torque: the hierarchical law, eq. (24)
as docs/control-law.md states it, and the baselines."""

from __future__ import annotations

import numpy as np
import pytest

import anat
from conftest import Case, close

PAPER_KP = [100.0, 35.0, 20.0, 25.0, 20.0]
PAPER_KD = [100.0, 1.85, 2.0, 4.0, 4.0]
V_EPS = 1e-3  # m/s or rad/s: the Coulomb term's tanh(q̇_d / V_EPS)


def friction(m: anat.Model, v, v_d) -> np.ndarray:
    """The model's friction as the laws compensate it: viscous on the measured
    velocity, Coulomb smoothed on the desired one."""
    return m.damping * v + m.coulomb * np.tanh(np.asarray(v_d) / V_EPS)


def eq24(m: anat.Model, kp, kd, q, v, q_d, v_d, a_d, robust=None) -> np.ndarray:
    """τ_i = [B(q̄_i) a*_i + C(q̄_i, q̄̇_i) v*_i + G(q̄_i)]_i + F_i q̇_i + F_c,i tanh(q̇_d,i / v_eps) + Kd_i S_i."""
    kp, kd = np.asarray(kp), np.asarray(kd)
    gamma = kp / kd
    e, ed = q_d - q, v_d - v
    s = ed + gamma * e
    tau = np.empty(m.dof)
    for i in range(m.dof):
        qb, vb, vs, as_ = q_d.copy(), v_d.copy(), v_d.copy(), a_d.copy()
        qb[i], vb[i] = q[i], v[i]
        vs[i] = v_d[i] + gamma[i] * e[i]
        as_[i] = a_d[i] + gamma[i] * ed[i]
        full = m.mass_matrix(qb) @ as_ + m.coriolis_matrix(qb, vb) @ vs + m.gravity_torque(qb)
        tau[i] = full[i] + friction(m, v, v_d)[i] + kd[i] * s[i]
        if robust is not None:
            k, phi = robust
            tau[i] += k[i] * np.clip(s[i] / phi[i], -1.0, 1.0)
    return tau


def states(n: int, rng: np.random.Generator, count: int = 20):
    for _ in range(count):
        q_d = rng.uniform(-1, 1, n)
        yield (q_d + 0.1 * rng.standard_normal(n), rng.standard_normal(n), q_d,
               rng.standard_normal(n), rng.standard_normal(n))


def gains(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(1, 100, n), rng.uniform(0.5, 20, n)


def test_hierarchical_paper_gains_anat(rng: np.random.Generator) -> None:
    m = anat.Model.anat()
    ctl = anat.HierarchicalController(m, PAPER_KP, PAPER_KD)
    assert ctl.name == "hierarchical" and ctl.dof == 5
    assert np.array_equal(ctl.kp, PAPER_KP) and np.array_equal(ctl.kd, PAPER_KD)
    for q, v, q_d, v_d, a_d in states(5, rng):
        assert close(ctl.torque(q, v, q_d, v_d, a_d), eq24(m, PAPER_KP, PAPER_KD, q, v, q_d, v_d, a_d))


def test_hierarchical_every_robot(case: Case, rng: np.random.Generator) -> None:
    m = case.model
    kp, kd = gains(m.dof, rng)
    ctl = anat.HierarchicalController(m, kp, kd)
    for q, v, q_d, v_d, a_d in states(m.dof, rng, 10):
        assert close(ctl.torque(q, v, q_d, v_d, a_d), eq24(m, kp, kd, q, v, q_d, v_d, a_d))


def test_hierarchical_robust(rng: np.random.Generator) -> None:
    m = anat.Model.anat()
    k, phi = rng.uniform(0, 2, 5), rng.uniform(0.01, 0.5, 5)
    ctl = anat.HierarchicalController(m, PAPER_KP, PAPER_KD, robust_k=k, robust_phi=phi)
    assert ctl.name == "hierarchical_robust"
    for q, v, q_d, v_d, a_d in states(5, rng):
        ref = eq24(m, PAPER_KP, PAPER_KD, q, v, q_d, v_d, a_d, robust=(k, phi))
        assert close(ctl.torque(q, v, q_d, v_d, a_d), ref)


def test_update_terms(rng: np.random.Generator) -> None:
    m = anat.Model.anat()
    ctl = anat.HierarchicalController(m, PAPER_KP, PAPER_KD)
    q, v, q_d, v_d, a_d = next(states(5, rng))
    out = ctl.update(q, v, q_d, v_d, a_d)
    assert set(out) == {"tau", "equivalent", "switching", "sliding"}
    gamma = np.divide(PAPER_KP, PAPER_KD)
    s = (v_d - v) + gamma * (q_d - q)
    assert close(out["sliding"], s)
    assert close(out["switching"], np.multiply(PAPER_KD, s))
    assert close(out["tau"], out["equivalent"] + out["switching"])
    assert np.array_equal(out["tau"], ctl.torque(q, v, q_d, v_d, a_d))


def test_at_the_desired_state_the_law_is_inverse_dynamics(case: Case, rng: np.random.Generator) -> None:
    """q = q_d, v = v_d: every bracket is the full model, S = 0."""
    m = case.model
    kp, kd = gains(m.dof, rng)
    q_d, v_d, a_d = rng.uniform(-1, 1, m.dof), rng.standard_normal(m.dof), rng.standard_normal(m.dof)
    tau = anat.HierarchicalController(m, kp, kd).torque(q_d, v_d, q_d, v_d, a_d)
    assert close(tau, m.rnea(q_d, v_d, a_d) + friction(m, v_d, v_d))


def test_baselines(rng: np.random.Generator) -> None:
    m = anat.Model.anat()
    kp, kd = gains(5, rng)
    lam = kp / kd
    pd = anat.PdGravityController(m, kp, kd)
    ct = anat.ComputedTorqueController(m, kp, kd)
    sl = anat.SlotineLiController(m, kp, kd)
    assert (pd.name, ct.name, sl.name) == ("pd_gravity", "computed_torque", "slotine_li")
    for c in (pd, ct, sl):
        assert isinstance(c, anat.Controller)
    for q, v, q_d, v_d, a_d in states(5, rng):
        e, ed = q_d - q, v_d - v
        b, c, g, f = m.mass_matrix(q), m.coriolis_matrix(q, v), m.gravity_torque(q), friction(m, v, v_d)
        assert close(pd.torque(q, v, q_d, v_d, a_d), g + kp * e + kd * ed)
        assert close(ct.torque(q, v, q_d, v_d, a_d), b @ (a_d + kd * ed + kp * e) + c @ v + g + f)
        s = ed + lam * e
        ref = b @ (a_d + lam * ed) + c @ (v_d + lam * e) + g + f + kd * s
        assert close(sl.torque(q, v, q_d, v_d, a_d), ref)


@pytest.mark.parametrize("cls", [anat.HierarchicalController, anat.PdGravityController,
                                 anat.ComputedTorqueController, anat.SlotineLiController])
def test_controller_keeps_its_own_model(cls) -> None:
    """A controller copies the model: nothing the caller does later changes it."""
    m = anat.Model.anat()
    ctl = cls(m, PAPER_KP, PAPER_KD)
    z = np.zeros(5)
    before = ctl.torque(z, z, z, z, z)
    del m
    assert np.array_equal(ctl.torque(z, z, z, z, z), before)
