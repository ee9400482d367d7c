"""Shared fixtures: sample models (ANAT, Panda, UR5) loaded both by anat and by
Pinocchio (the reference), seeded random states."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import pytest

import anat

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent.parent  # the repository
URDF_DIR = ROOT / "tests" / "data" / "urdf"

#: Relative tolerance of every comparison with Pinocchio: |a - b| <= TOL (1 + |b|_max).
TOL = 1e-10


def close(a: np.ndarray, b: np.ndarray, tol: float = TOL) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, (a.shape, b.shape)
    return bool(np.max(np.abs(a - b), initial=0.0) <= tol * (1.0 + np.max(np.abs(b), initial=0.0)))


@dataclass
class Case:
    """One robot, loaded twice."""

    name: str
    urdf: str  # URDF text
    path: Optional[Path]
    tip: str
    locked: dict[str, float]
    armature: dict[str, float]
    model: anat.Model
    pin_model: object  # pinocchio.Model
    to_pin_q: Callable[[np.ndarray], np.ndarray]

    def random_state(self, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
        n = self.model.dof
        lim = self.model.position_limits
        lo = np.where(np.isfinite(lim[0]), lim[0], -math.pi)
        hi = np.where(np.isfinite(lim[1]), lim[1], math.pi)
        q = rng.uniform(lo, hi)
        return q, rng.standard_normal(n), rng.standard_normal(n), rng.standard_normal(n)


def _pin_build(text: str, locked: dict[str, float], armature: dict[str, float]):
    import pinocchio as pin

    full = pin.buildModelFromXML(text)
    gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.zeros(3))
    full.gravity = gravity

    def set1(model, q, jid: int, value: float) -> None:
        j = model.joints[jid]
        if j.nq == 1:
            q[j.idx_q] = value
        else:  # continuous: (cos, sin)
            q[j.idx_q], q[j.idx_q + 1] = math.cos(value), math.sin(value)

    if locked:
        qref = pin.neutral(full)
        ids = []
        for name, val in locked.items():
            jid = full.getJointId(name)
            set1(full, qref, jid, val)
            ids.append(jid)
        model = pin.buildReducedModel(full, ids, qref)
    else:
        model = full
    model.gravity = gravity
    for name, a in armature.items():
        j = model.joints[model.getJointId(name)]
        model.armature[j.idx_v] = a

    def to_pin_q(q: np.ndarray) -> np.ndarray:
        out = pin.neutral(model)
        for k, jid in enumerate(range(1, model.njoints)):
            set1(model, out, jid, float(q[k]))
        return out

    return model, to_pin_q


def _case(name: str, text: str, path: Optional[Path], tip: str, locked: dict[str, float], armature: dict[str, float]) -> Case:
    if path is not None:
        m = anat.Model.from_urdf(path, tip=tip, lock=locked or None, armature=armature or None)
    else:
        m = anat.Model.from_urdf_string(text, tip=tip, lock=locked or None, armature=armature or None)
    pm, to_pin_q = _pin_build(text, locked, armature)
    assert pm.nv == m.dof
    assert [pm.names[i] for i in range(1, pm.njoints)] == m.joint_names
    return Case(name, text, path, tip, locked, armature, m, pm, to_pin_q)


ANAT_ARMATURE = {"joint1": 0.5, "joint2": 0.05, "joint3": 0.05, "joint4": 0.05, "joint5": 0.02}


def make_case(name: str) -> Case:
    if name == "panda":
        p = URDF_DIR / "panda.urdf"
        return _case(name, p.read_text(), p, "panda_hand_tcp", {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}, {})
    if name == "ur5":
        p = URDF_DIR / "ur5.urdf"
        return _case(name, p.read_text(), p, "tool0", {}, {})
    if name == "anat":  # the experiment model: joints 6, 7 locked, drive armature
        return _case(name, anat.anat_urdf(), None, "tool", {"joint6": 0.0, "joint7": 0.0}, ANAT_ARMATURE)
    if name == "anat7":  # all 7 joints, joint 7 continuous, no armature
        return _case(name, anat.anat_urdf(), None, "tool", {}, {})
    raise KeyError(name)


ROBOTS = ["panda", "ur5", "anat", "anat7"]


@pytest.fixture(scope="session", params=ROBOTS)
def case(request: pytest.FixtureRequest) -> Case:
    pytest.importorskip("pinocchio")
    return make_case(request.param)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def ideal_run() -> "anat.SimulationResult":
    """The paper's experiment on the ideal plant (shared by several tests)."""
    return anat.simulate(preset="ideal")
