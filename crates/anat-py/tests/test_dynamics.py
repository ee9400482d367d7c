"""Every Model function against Pinocchio (the reference implementation) at
seeded random states, relative tolerance 1e-10: Panda (fingers locked, tip
panda_hand_tcp), UR5 (tip tool0), the ANAT experiment model (joints 6, 7
locked, drive armature) and the full 7-joint ANAT (joint 7 continuous)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import anat
from conftest import Case, close

SAMPLES = 25
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def pin_mass(case: Case, qp: np.ndarray) -> np.ndarray:
    d = case.pin_model.createData()
    m = pin.crba(case.pin_model, d, qp).copy()
    return np.triu(m) + np.triu(m, 1).T


def test_model_metadata(case: Case) -> None:
    pm = case.pin_model
    assert case.model.dof == pm.nv
    assert case.model.tip == case.tip
    assert np.allclose(case.model.damping, pm.damping, rtol=0, atol=0)
    assert np.allclose(case.model.armature, pm.armature, rtol=0, atol=0)
    assert np.allclose(case.model.gravity, [0, 0, -9.81])
    assert np.array_equal(case.model.effort_limits, pm.effortLimit)
    kinds = ["prismatic" if "P" in pm.joints[i].shortname() else "revolute" for i in range(1, pm.njoints)]
    assert case.model.joint_types == kinds


def test_rnea(case: Case, rng: np.random.Generator) -> None:
    d = case.pin_model.createData()
    for _ in range(SAMPLES):
        q, v, a, _ = case.random_state(rng)
        qp = case.to_pin_q(q)
        assert close(case.model.rnea(q, v, a), pin.rnea(case.pin_model, d, qp, v, a))


def test_mass_matrix(case: Case, rng: np.random.Generator) -> None:
    for _ in range(SAMPLES):
        q, *_ = case.random_state(rng)
        b = case.model.mass_matrix(q)
        assert b.shape == (case.model.dof, case.model.dof)
        assert close(b, pin_mass(case, case.to_pin_q(q)))
        assert np.array_equal(b, b.T)


def test_coriolis_matrix(case: Case, rng: np.random.Generator) -> None:
    d = case.pin_model.createData()
    for _ in range(SAMPLES):
        q, v, *_ = case.random_state(rng)
        c = pin.computeCoriolisMatrix(case.pin_model, d, case.to_pin_q(q), v)
        assert close(case.model.coriolis_matrix(q, v), c)


def test_gravity_torque(case: Case, rng: np.random.Generator) -> None:
    d = case.pin_model.createData()
    for _ in range(SAMPLES):
        q, *_ = case.random_state(rng)
        g = pin.computeGeneralizedGravity(case.pin_model, d, case.to_pin_q(q))
        assert close(case.model.gravity_torque(q), g)


def test_forward_dynamics(case: Case, rng: np.random.Generator) -> None:
    d = case.pin_model.createData()
    for _ in range(SAMPLES):
        q, v, _, tau = case.random_state(rng)
        ref = pin.aba(case.pin_model, d, case.to_pin_q(q), v, tau)
        assert close(case.model.forward_dynamics(q, v, tau), np.ravel(ref))


def test_modified_rnea(case: Case, rng: np.random.Generator) -> None:
    """B a + C(q, v) w + G with Pinocchio's Christoffel-consistent C."""
    d = case.pin_model.createData()
    for _ in range(SAMPLES):
        q, v, a, w = case.random_state(rng)
        qp = case.to_pin_q(q)
        c = pin.computeCoriolisMatrix(case.pin_model, d, qp, v).copy()
        g = pin.computeGeneralizedGravity(case.pin_model, d, qp).copy()
        ref = pin_mass(case, qp) @ a + c @ w + g
        assert close(case.model.modified_rnea(q, v, w, a), ref)


def test_tip_pose_and_jacobian(case: Case, rng: np.random.Generator) -> None:
    pm = case.pin_model
    d = pm.createData()
    fid = pm.getFrameId(case.tip)
    for _ in range(SAMPLES):
        q, *_ = case.random_state(rng)
        qp = case.to_pin_q(q)
        pin.framesForwardKinematics(pm, d, qp)
        pose = case.model.tip_pose(q)
        assert pose.shape == (4, 4)
        assert close(pose, d.oMf[fid].homogeneous)
        assert close(case.model.tip_position(q), d.oMf[fid].translation)
        j = case.model.jacobian(q)
        assert j.shape == (6, case.model.dof)
        assert close(j, pin.computeFrameJacobian(pm, d, qp, fid, LWA))


def test_identities(case: Case, rng: np.random.Generator) -> None:
    """rnea = B a + C v + G; forward_dynamics inverts rnea; Ḃ − 2C skew."""
    m = case.model
    for _ in range(5):
        q, v, a, tau = case.random_state(rng)
        lhs = m.rnea(q, v, a)
        rhs = m.mass_matrix(q) @ a + m.coriolis_matrix(q, v) @ v + m.gravity_torque(q)
        assert close(lhs, rhs, 1e-11)
        assert close(m.rnea(q, v, m.forward_dynamics(q, v, tau)), tau, 1e-9)
        h = 1e-6
        bdot = (m.mass_matrix(q + h * v) - m.mass_matrix(q - h * v)) / (2 * h)
        n = bdot - 2 * m.coriolis_matrix(q, v)
        assert np.max(np.abs(n + n.T)) < 1e-6 * (1 + np.max(np.abs(bdot)))


def test_inputs_any_float_sequence(case: Case) -> None:
    m = case.model
    n = m.dof
    ref = m.gravity_torque(np.zeros(n))
    for q in ([0.0] * n, (0,) * n, np.zeros(n, dtype=np.float32), np.zeros(n, dtype=np.int64),
              np.zeros(2 * n)[::2], range(0, 0 * n, 1) if False else [0] * n):
        out = m.gravity_torque(q)
        assert out.dtype == np.float64 and out.shape == (n,)
        assert np.array_equal(out, ref)
    # Outputs are new arrays: writing to one does not change the next.
    out = m.gravity_torque([0.0] * n)
    out[:] = 42.0
    assert np.array_equal(m.gravity_torque([0.0] * n), ref)


def test_anat_helpers() -> None:
    m = anat.Model.anat()
    assert m.dof == 5 and m.joint_names == [f"joint{i}" for i in range(1, 6)]
    assert m.tip == "tool"
    assert m.joint_types == ["prismatic"] + ["revolute"] * 4
    text = anat.anat_urdf()
    assert text.count("<joint ") == 8 and 'name="joint7"' in text
    m6 = anat.Model.anat(q6=0.3, q7=-0.7)
    assert not np.allclose(m6.tip_position(np.zeros(5)), m.tip_position(np.zeros(5)))
    # Eq. (5) of the paper at a random posture.
    q = np.array([0.05, 0.3, -0.2, 0.4, 0.1])
    L1, L2, L, L3, L4 = 0.10, 0.30, 0.20, 0.12, 0.10
    q6 = 0.3
    a2, a23, a234, a2345 = q[1], q[1] + q[2], q[1] + q[2] + q[3], q[1:].sum()
    x = L4 * np.cos(a2345) * np.sin(q6) + L3 * np.cos(a2345) + L * (np.cos(a234) + np.cos(a23) + np.cos(a2)) + L1
    y = L4 * np.sin(a2345) * np.sin(q6) + L3 * np.sin(a2345) + L * (np.sin(a234) + np.sin(a23) + np.sin(a2))
    z = -L4 * np.cos(q6) + L2 + q[0]
    assert np.allclose(m6.tip_position(q), [x, y, z], atol=1e-12)


@pytest.mark.parametrize("gravity", [[0.0, 0.0, 0.0], [0.0, 9.81, 0.0]])
def test_gravity_option(gravity: list[float]) -> None:
    m = anat.Model.from_urdf_string(anat.anat_urdf(), tip="tool", lock={"joint6": 0.0, "joint7": 0.0}, gravity=gravity)
    assert np.array_equal(m.gravity, gravity)
    g = m.gravity_torque(np.zeros(5))
    if gravity == [0.0, 0.0, 0.0]:
        assert np.array_equal(g, np.zeros(5))
    else:
        assert g[0] == 0.0 and np.any(g[1:] != 0.0)
    m2 = anat.Model.anat().with_gravity(gravity)
    assert np.array_equal(m2.gravity, gravity)
