"""A URDF with no moving joint is a model with 0 DOF (Pinocchio's nq = nv = 0):
empty dynamics, the frame poses of a fixed tree; the controllers refuse it,
naming why. And every method a dynamically sized model serves checks the
length of its inputs, naming the argument."""

from __future__ import annotations

import importlib.metadata as md
import pickle
from pathlib import Path

import numpy as np
import pytest

import anat
from conftest import URDF_DIR, close

FIXED = """<?xml version="1.0"?>
<robot name="bolted">
  <link name="base"/>
  <joint name="bolt" type="fixed"><parent link="base"/><child link="plate"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.5"/></joint>
  <link name="plate"><inertial><origin xyz="0.1 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="arm" type="fixed"><parent link="plate"/><child link="sensor"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/></joint>
  <link name="sensor"/>
</robot>
"""


def rz(angle: float, xyz: tuple[float, float, float]) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = xyz
    return t


def test_a_fixed_tree_loads_with_zero_dof() -> None:
    m = anat.Model.from_urdf_string(FIXED)
    assert m.dof == 0
    assert m.joint_names == [] and m.joint_types == []
    assert m.tip == "sensor"
    z = np.zeros(0)
    assert m.rnea(z, z, z).shape == (0,)
    assert m.gravity_torque(z).shape == (0,)
    assert m.mass_matrix(z).shape == (0, 0)
    assert m.crba(z).shape == (0, 0)
    assert m.coriolis_matrix(z, z).shape == (0, 0)
    assert m.forward_dynamics(z, z, z).shape == (0,)
    assert m.aba([], [], []).shape == (0,)
    assert m.jacobian(z).shape == (6, 0)
    assert m.frame_jacobian(z, "plate").shape == (6, 0)
    assert m.position_limits.shape == (2, 0)
    assert m.damping.shape == (0,)
    # By hand: the plate 0.1 m up, turned 0.5 rad about z; the sensor 0.2 m
    # along the plate's x.
    plate = rz(0.5, (0.0, 0.0, 0.1))
    sensor = plate @ rz(0.0, (0.2, 0.0, 0.0))
    assert close(m.frame_pose(z, "plate"), plate)
    assert close(m.tip_pose(z), sensor)
    assert close(m.tip_position(z), sensor[:3, 3])
    assert close(m.frame_pose(z, "base"), np.eye(4))
    # Stacked states of no joint: K rows of nothing.
    assert m.rnea(np.zeros((3, 0)), z, z).shape == (3, 0)
    assert m.mass_matrix(np.zeros((2, 0))).shape == (2, 0, 0)
    assert m.tip_pose(np.zeros((2, 0))).shape == (2, 4, 4)
    # Still a joint vector of the model's size: nothing else.
    with pytest.raises(ValueError, match="`q` has length 1, expected 0"):
        m.rnea([0.0], z, z)
    # Pickled and back: the same model.
    assert pickle.loads(pickle.dumps(m)) == m


def test_everything_locked_is_a_zero_dof_model() -> None:
    m = anat.Model.from_urdf(URDF_DIR / "ur5.urdf", tip="tool0")
    q = np.array([0.1, -0.4, 0.7, 0.2, -0.3, 0.5])
    locked = anat.Model.from_urdf(URDF_DIR / "ur5.urdf", tip="tool0", lock=dict(zip(m.joint_names, q)))
    assert locked.dof == 0
    # The same poses (the locked placements are folded once: rounding only).
    assert close(locked.tip_pose([]), m.tip_pose(q), 1e-14)
    for link in ["shoulder_link", "forearm_link", "wrist_3_link"]:
        assert close(locked.frame_pose([], link), m.frame_pose(q, link), 1e-14), link


def test_the_control_stack_refuses_a_zero_dof_model_naming_why() -> None:
    m = anat.Model.from_urdf_string(FIXED)
    with pytest.raises(ValueError, match="no moving joint.*nothing to control"):
        anat.PdGravityController(m, kp=[], kd=[])
    with pytest.raises(ValueError, match="no moving joint"):
        m.rnea_derivatives([], [], [])


def example_robot_data_file(rel: str) -> Path:
    dist = md.distribution("example-robot-data")
    for f in dist.files or []:
        if str(f).endswith(rel):
            return Path(str(dist.locate_file(f)))
    pytest.skip(f"example-robot-data has no {rel}")


def test_quadrotor_frames_match_pinocchio() -> None:
    pin = pytest.importorskip("pinocchio")
    path = example_robot_data_file("hector_description/robots/quadrotor_base.urdf")
    pm = pin.buildModelFromUrdf(str(path))
    assert pm.nq == pm.nv == 0
    m = anat.Model.from_urdf(path)
    assert m.dof == 0
    pd = pm.createData()
    pin.framesForwardKinematics(pm, pd, np.zeros(0))
    links = [f.name for f in pm.frames if f.type == pin.FrameType.BODY]
    assert links
    for link in links:
        assert close(m.frame_pose(np.zeros(0), link), pd.oMf[pm.getFrameId(link)].homogeneous), link
    assert m.mass_matrix([]).shape == (0, 0) == pin.crba(pm, pd, np.zeros(0)).shape


@pytest.fixture(scope="module")
def human() -> anat.Model:
    return anat.Model.from_urdf(URDF_DIR / "human.urdf", tip="right_hand")


def test_every_dyn_entry_point_checks_its_inputs(human) -> None:
    m = human
    n = m.dof
    assert n > 12
    ok = np.zeros(n)
    calls = {
        "rnea": ["q", "v", "a"],
        "modified_rnea": ["q", "v", "w", "a"],
        "mass_matrix": ["q"],
        "crba": ["q"],
        "coriolis_matrix": ["q", "v"],
        "gravity_torque": ["q"],
        "forward_dynamics": ["q", "v", "tau"],
        "aba": ["q", "v", "tau"],
        "tip_pose": ["q"],
        "tip_position": ["q"],
        "jacobian": ["q"],
    }
    for method, names in calls.items():
        f = getattr(m, method)
        f(*[ok] * len(names))
        for k, name in enumerate(names):
            for bad_len in (n - 1, n + 1, 0):
                args = [ok] * len(names)
                args[k] = np.zeros(bad_len)
                with pytest.raises(ValueError, match=f"`{name}` has length {bad_len}, expected {n}"):
                    f(*args)
            args = [ok] * len(names)
            args[k] = np.full(n, np.nan)
            with pytest.raises(ValueError, match=name):
                f(*args)
            args[k] = np.zeros((2, n + 1))
            with pytest.raises(ValueError, match=f"`{name}` has shape \\(2, {n + 1}\\)"):
                f(*args)
    for method in ("frame_pose", "frame_jacobian"):
        getattr(m, method)(ok, "right_hand")
        with pytest.raises(ValueError, match=f"`q`.*{n}"):
            getattr(m, method)(np.zeros(n - 1), "right_hand")
        with pytest.raises(ValueError, match="q"):
            getattr(m, method)(np.full(n, np.inf), "right_hand")
    with pytest.raises(ValueError, match="gravity"):
        m.with_gravity([0.0, -9.81])
