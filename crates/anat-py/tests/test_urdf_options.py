"""URDF loading options from Python: the inertia policy (warn / strict /
balance), mimic joints (independent, warned / coupled, against Pinocchio's
``mimic=True`` model) and their warnings as ``anat.UrdfWarning``."""

from __future__ import annotations

import importlib.metadata as md
import warnings
from pathlib import Path

import numpy as np
import pytest

import anat
from conftest import ROOT, URDF_DIR, close

BAD = ROOT / "crates" / "anat-core" / "tests" / "data" / "bad_urdf"


def erd(relative: str) -> Path:
    """A file of the installed example-robot-data."""
    dist = md.distribution("example-robot-data")
    for f in dist.files or []:
        if str(f).endswith(relative):
            return Path(str(dist.locate_file(f)))
    pytest.skip(f"example-robot-data has no {relative}")


def test_warnings_are_user_warnings() -> None:
    assert issubclass(anat.UrdfWarning, UserWarning)


def test_inertia_warn_names_link_inequality_and_excess() -> None:
    # l2: principal moments (0.01, 0.01, 0.05) kg m^2.
    with pytest.warns(anat.UrdfWarning) as rec:
        m = anat.Model.from_urdf(BAD / "triangle_inertia.urdf")
    msgs = [str(w.message) for w in rec]
    assert len(msgs) == 1, msgs
    for word in ("link 'l2'", "5.000e-2 kg·m²", "by 3.000e-2 kg·m²", "triangle inequality"):
        assert word in msgs[0], msgs[0]
    assert m.dof == 2


def test_inertia_strict_refuses() -> None:
    with pytest.raises(anat.UrdfError, match=r"link 'l2' <inertial>.*triangle inequality"):
        anat.Model.from_urdf(BAD / "triangle_inertia.urdf", inertia="strict")
    with pytest.raises(anat.UrdfError, match=r"link 'l2' <inertial>.*eigenvalue -4"):
        anat.Model.from_urdf(BAD / "non_psd_inertia.urdf", inertia="strict")


def test_inertia_balance_repairs_and_reports() -> None:
    with pytest.warns(anat.UrdfWarning, match=r"link 'l2'.*balanced.*change 1\.732e-2 kg·m²"):
        m = anat.Model.from_urdf(BAD / "triangle_inertia.urdf", inertia="balance")
    # The repaired inertia (0.02, 0.02, 0.04) about the COM at the joint axis z:
    # M = izz = 0.04 kg m^2 (the COM is on the axis).
    assert close(m.mass_matrix([0.0, 0.0])[1, 1], 0.04)


def test_inertia_policies_on_anymal() -> None:
    """ANYmal's CAD inertias break the triangle inequality on several links."""
    path = erd("anymal_b_simple_description/robots/anymal.urdf")
    with pytest.warns(anat.UrdfWarning) as rec:
        anat.Model.from_urdf(path, tip="RH_FOOT")
    kept = [str(w.message) for w in rec if "loaded as written" in str(w.message)]
    assert kept and all("link '" in k and "kg·m²" in k and "triangle" in k for k in kept), kept
    with pytest.raises(anat.UrdfError, match="triangle inequality"):
        anat.Model.from_urdf(path, tip="RH_FOOT", inertia="strict")
    with pytest.warns(anat.UrdfWarning) as rec:
        anat.Model.from_urdf(path, tip="RH_FOOT", inertia="balance")
    assert len([w for w in rec if "balanced" in str(w.message)]) == len(kept)


def test_an_unknown_policy_is_a_value_error() -> None:
    with pytest.raises(ValueError, match=r"inertia = `lenient`.*warn, strict, balance"):
        anat.Model.from_urdf(BAD / "triangle_inertia.urdf", inertia="lenient")
    with pytest.raises(ValueError, match=r"mimic = `locked`.*independent, coupled"):
        anat.Model.from_urdf_string("<robot/>", mimic="locked")


def test_a_mimic_joint_is_independent_by_default_and_warned() -> None:
    with pytest.warns(anat.UrdfWarning, match=r"joint 'panda_finger_joint2' mimics 'panda_finger_joint1'"):
        m = anat.Model.from_urdf(URDF_DIR / "panda.urdf", tip="panda_hand_tcp")
    assert m.dof == 9


def test_coupled_panda_hand_matches_pinocchio_mimic() -> None:
    pin = pytest.importorskip("pinocchio")
    path = URDF_DIR / "panda.urdf"
    with warnings.catch_warnings():
        warnings.simplefilter("error", anat.UrdfWarning)  # coupled: nothing to warn
        c = anat.Model.from_urdf(path, tip="panda_hand_tcp", mimic="coupled")
    assert isinstance(c, anat.CoupledModel)
    assert c.dof == 8 and c.model.dof == 9
    assert c.joint_names[-1] == "panda_finger_joint1"
    g = c.coupling_matrix
    assert g.shape == (9, 8) and g[8, 7] == 1.0 and g[7, 7] == 1.0
    pm = pin.buildModelFromUrdf(str(path), mimic=True)
    d = pm.createData()
    tcp = pm.getFrameId("panda_hand_tcp")
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = rng.uniform(pm.lowerPositionLimit, pm.upperPositionLimit)
        v, a, tau = (rng.standard_normal(8) for _ in range(3))
        assert close(c.rnea(q, v, a), pin.rnea(pm, d, q, v, a))
        mp = pin.crba(pm, d, q)
        mp = np.triu(mp) + np.triu(mp, 1).T
        assert close(c.mass_matrix(q), mp)
        ddq = np.linalg.solve(mp, tau - pin.nonLinearEffects(pm, d, q, v))
        assert close(c.forward_dynamics(q, v, tau), ddq)
        pin.framesForwardKinematics(pm, d, q)
        assert close(c.tip_pose(q), d.oMf[tcp].homogeneous)
        # J_r = J G: the full model's Jacobian at q_full, times G.
        assert close(c.jacobian(q), c.model.jacobian(c.full_positions(q)) @ g)
    with pytest.raises(ValueError, match="length 9, expected 8"):
        c.rnea(np.zeros(9), np.zeros(8), np.zeros(8))


@pytest.mark.parametrize("file", ["triangle_inertia.urdf", "non_psd_inertia.urdf"])
def test_inertias_kept_as_written_match_pinocchio(file: str) -> None:
    """`warn` keeps the file's inertia on a moving link, as Pinocchio does."""
    pin = pytest.importorskip("pinocchio")
    with pytest.warns(anat.UrdfWarning, match="loaded as written"):
        m = anat.Model.from_urdf(BAD / file)
    pm = pin.buildModelFromUrdf(str(BAD / file))
    pm.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.zeros(3))
    d = pm.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, a, tau = (rng.uniform(-1, 1, 2) for _ in range(4))
        assert close(m.rnea(q, v, a), pin.rnea(pm, d, q, v, a))
        mp = pin.crba(pm, d, q)
        assert close(m.mass_matrix(q), np.triu(mp) + np.triu(mp, 1).T)
        assert close(m.forward_dynamics(q, v, tau), pin.aba(pm, d, q, v, tau))
