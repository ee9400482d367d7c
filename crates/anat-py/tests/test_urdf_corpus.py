"""Every URDF of ``example-robot-data`` that Pinocchio loads also loads in anat
with default options, and its dynamics agree with Pinocchio's.

The files are found from the installed ``example-robot-data`` distribution
(its ``.urdf`` files under ``share/example-robot-data/robots``). Pinocchio is
the reference: ``buildModelFromUrdf(path)`` (fixed base, mimic joints
independent, its default), gravity (0, 0, -9.81). At a few seeded random states
RNEA, CRBA and ABA must agree to 1e-10 relative in the max norm:
``max|anat - pin| <= 1e-10 (1 + max|pin|)``.

Every DOF loads, 0 included: the files with no moving joint (the fixed-base
quadrotors: Pinocchio gives nq = nv = 0) give empty dynamics on both sides,
and their frame poses are compared with Pinocchio's too. Where the mass
matrix is singular (romeo: a joint whose subtree carries no inertia about
its axis) RNEA and CRBA are compared and forward dynamics must raise
``ValueError`` (anat_core's ``Error::SingularMassMatrix``) naming the joint.
A multi-leaf tree that the loader still refuses without a tip link is loaded
with its first leaf as the tip, and counted.
"""

from __future__ import annotations

import importlib.metadata as md
import math
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import anat

pin = pytest.importorskip("pinocchio")

TOL = 1e-10
STATES = 3


def corpus() -> list[Path]:
    dist = md.distribution("example-robot-data")
    files = [Path(str(dist.locate_file(f))) for f in dist.files or [] if str(f).endswith(".urdf")]
    return sorted(f for f in files if "example-robot-data/robots" in f.as_posix())


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b), initial=0.0) / (1.0 + np.max(np.abs(b), initial=0.0)))


def leaves(path: Path) -> list[str]:
    """Leaf links in file order (independently of the loader)."""
    root = ET.parse(path).getroot()
    parents = {j.find("parent").get("link") for j in root.iter("joint") if j.find("parent") is not None}
    return [l.get("name") for l in root.findall("link") if l.get("name") not in parents]


def load(path: Path) -> tuple[anat.Model, bool, list[str]]:
    """anat's model with default options (or, if the loader still needs a tip
    on a multi-leaf tree, with the first leaf); whether the tip was given; the
    warnings raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            m = anat.Model.from_urdf(path)
            tipped = False
        except anat.UrdfError:
            lv = leaves(path)
            if len(lv) < 2:
                raise
            m = anat.Model.from_urdf(path, tip=lv[0])
            tipped = True
    for w in caught:
        assert issubclass(w.category, anat.UrdfWarning), w
    return m, tipped, [str(w.message) for w in caught]


def pin_q(pm, names: list[str], q: np.ndarray) -> np.ndarray:
    """anat's joint vector (one angle per joint) as Pinocchio's configuration."""
    qp = pin.neutral(pm)
    for name, x in zip(names, q):
        j = pm.joints[pm.getJointId(name)]
        if j.nq == 1:
            qp[j.idx_q] = x
        else:  # continuous: (cos, sin)
            qp[j.idx_q], qp[j.idx_q + 1] = math.cos(x), math.sin(x)
    return qp


def test_every_urdf_pinocchio_loads_agrees_with_pinocchio() -> None:
    files = corpus()
    assert len(files) >= 60, f"example-robot-data has only {len(files)} URDF files"
    rng = np.random.default_rng(17)
    pin_loaded, loaded, tipped, no_joint = 0, 0, 0, []
    singular: list[str] = []
    worst = {"rnea": (0.0, ""), "crba": (0.0, ""), "aba": (0.0, "")}
    failures: list[str] = []
    warned = 0
    for path in files:
        try:
            pm = pin.buildModelFromUrdf(str(path))
        except Exception as e:  # noqa: BLE001 - Pinocchio's own refusal
            print(f"pinocchio refuses {path.name}: {str(e).splitlines()[0][:80]}")
            continue
        pin_loaded += 1
        label = path.relative_to(path.parents[2]).as_posix()
        try:
            m, tip_given, msgs = load(path)
        except anat.UrdfError as e:
            failures.append(f"{label}: not loaded: {e}")
            continue
        loaded += 1
        tipped += tip_given
        warned += bool(msgs)
        pm.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.zeros(3))
        d = pm.createData()
        names = m.joint_names
        if m.dof != pm.nv or sorted(names) != sorted(pm.names[1:]):
            failures.append(f"{label}: joints {names} vs Pinocchio's {list(pm.names[1:])}")
            continue
        if pm.nv == 0:
            # A fixed tree: the poses of its links are all there is to compare.
            no_joint.append(label)
            pin.framesForwardKinematics(pm, d, np.zeros(0))
            for f in pm.frames:
                if f.type == pin.FrameType.BODY:
                    e = rel_err(m.frame_pose(np.zeros(0), f.name), d.oMf[pm.getFrameId(f.name)].homogeneous)
                    if not e <= TOL:
                        failures.append(f"{label}: pose of {f.name} differs by {e:.2e}")
        # Pinocchio's order of the same joints.
        order = [pm.joints[pm.getJointId(n)].idx_v for n in names]
        lim = m.position_limits
        lo = np.where(np.isfinite(lim[0]), lim[0], -math.pi)
        hi = np.where(np.isfinite(lim[1]), lim[1], math.pi)
        for _ in range(STATES):
            q = rng.uniform(lo, hi)
            v, a, tau = (rng.standard_normal(m.dof) for _ in range(3))
            qp = pin_q(pm, names, q)

            def to_pin(x: np.ndarray) -> np.ndarray:
                out = np.zeros(pm.nv)
                out[order] = x
                return out

            ref_tau = pin.rnea(pm, d, qp, to_pin(v), to_pin(a))[order]
            mp = pin.crba(pm, d, qp)
            mp = (np.triu(mp) + np.triu(mp, 1).T)[np.ix_(order, order)]
            ref_ddq = pin.aba(pm, d, qp, to_pin(v), to_pin(tau))[order]
            checks = [("rnea", m.rnea(q, v, a), ref_tau), ("crba", m.mass_matrix(q), mp)]
            ev = np.linalg.eigvalsh(mp)
            if ev.size == 0 or ev.min() > 1e-12 * ev.max():
                checks.append(("aba", m.forward_dynamics(q, v, tau), ref_ddq))
            else:
                # A joint whose subtree carries no inertia: M is singular and
                # forward dynamics has no answer; anat says so, naming the
                # joint, instead of returning Pinocchio's unbounded accelerations.
                with pytest.raises(ValueError, match=r"the mass matrix is singular: joint \d+ '") as err:
                    m.forward_dynamics(q, v, tau)
                if label not in [s for s, _ in singular]:
                    singular.append((label, str(err.value)))
            for what, got, ref in checks:
                e = rel_err(got, ref)
                if e > worst[what][0]:
                    worst[what] = (e, label)
                if not e <= TOL:
                    failures.append(f"{label}: {what} differs by {e:.2e} (relative, max norm)")
    print(
        f"\nexample-robot-data: {len(files)} URDF files, Pinocchio loads {pin_loaded}; "
        f"anat loads {loaded} and agrees on RNEA/CRBA/ABA at {STATES} states each "
        f"({tipped} of them given a tip, {warned} with warnings); "
        f"{len(no_joint)} of them without a moving joint (0 DOF: {', '.join(no_joint)})"
    )
    for label, msg in singular:
        print(f"  {label}: ABA not compared, M is singular; anat raises ValueError: {msg}")
    for what, (e, label) in worst.items():
        print(f"  worst {what}: {e:.1e} ({label})")
    assert not failures, "\n".join(failures)
    assert loaded == pin_loaded, (loaded, pin_loaded)
    assert len(no_joint) == 2, no_joint
    assert pin_loaded == 68, pin_loaded
