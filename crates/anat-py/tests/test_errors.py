"""Every bad input kind raises the documented exception with a message naming
the argument; nothing crashes the interpreter (checked in a subprocess)."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import anat
from conftest import URDF_DIR

Z5 = [0.0] * 5


@pytest.fixture(scope="module")
def m() -> anat.Model:
    return anat.Model.anat()


@pytest.mark.parametrize("method,nargs", [
    ("rnea", 3), ("mass_matrix", 1), ("coriolis_matrix", 2), ("gravity_torque", 1),
    ("forward_dynamics", 3), ("tip_pose", 1), ("tip_position", 1), ("jacobian", 1), ("modified_rnea", 4),
])
def test_wrong_length_and_nonfinite(m: anat.Model, method: str, nargs: int) -> None:
    f = getattr(m, method)
    names = {"rnea": "qva", "coriolis_matrix": "qv", "forward_dynamics": ["q", "v", "tau"],
             "modified_rnea": ["q", "v", "w", "a"]}.get(method, "q")
    for k in range(nargs):
        args = [Z5] * nargs
        args[k] = [0.0] * 4
        with pytest.raises(ValueError, match=rf"`{names[k]}` has length 4, expected 5"):
            f(*args)
        for bad in (math.nan, math.inf, -math.inf):
            args = [Z5] * nargs
            args[k] = [0.0, 0.0, bad, 0.0, 0.0]
            with pytest.raises(ValueError, match=rf"`{names[k]}`\[2\] is not finite"):
                f(*args)


def test_wrong_types(m: anat.Model) -> None:
    with pytest.raises(TypeError, match="`q`"):
        m.gravity_torque("abcde")
    with pytest.raises(TypeError, match="`q`"):
        m.gravity_torque(None)
    with pytest.raises(TypeError, match="`q`"):
        m.gravity_torque([0, 0, "x", 0, 0])
    with pytest.raises(ValueError, match=r"`q` must be 1-D \(5,\) \(one state\) or 2-D \(K, 5\)"):
        m.gravity_torque(np.zeros((1, 5, 1)))
    with pytest.raises(ValueError, match="`q` has length 0"):
        m.gravity_torque(np.zeros(0))


def test_missing_file() -> None:
    with pytest.raises(FileNotFoundError) as ei:
        anat.Model.from_urdf("/nonexistent/robot.urdf")
    assert ei.value.filename == "/nonexistent/robot.urdf"
    with pytest.raises(IsADirectoryError):
        anat.Model.from_urdf(URDF_DIR)


def test_urdf_errors(tmp_path: Path) -> None:
    assert issubclass(anat.UrdfError, ValueError)
    with pytest.raises(anat.UrdfError, match="malformed URDF"):
        anat.Model.from_urdf_string("<robot name='x'><link name='a'>")
    with pytest.raises(anat.UrdfError, match="tip link 'nope' does not exist"):
        anat.Model.from_urdf_string(anat.anat_urdf(), tip="nope")
    with pytest.raises(anat.UrdfError, match="cannot lock joint 'nope'"):
        anat.Model.from_urdf_string(anat.anat_urdf(), tip="tool", lock={"nope": 0.0})
    # The Panda has two leaves (the fingers) and a mimic joint: it loads, as
    # in Pinocchio, without a tip and with a warning naming the mimic joint.
    with pytest.warns(anat.UrdfWarning, match="'panda_finger_joint2' mimics 'panda_finger_joint1'"):
        m = anat.Model.from_urdf(URDF_DIR / "panda.urdf")
    assert m.tip is None and m.dof == 9
    p = tmp_path / "bad.urdf"
    p.write_text("<robot name='x'><link name='a'><inertial><mass value='-1'/></inertial></link></robot>")
    with pytest.raises(anat.UrdfError, match=str(p)):
        anat.Model.from_urdf(p)


def test_bad_options() -> None:
    with pytest.raises(ValueError, match="`gravity` has length 2"):
        anat.Model.from_urdf_string(anat.anat_urdf(), tip="tool", gravity=[0.0, 1.0])
    with pytest.raises(ValueError, match=r"`lock`\['joint6'\] is not finite"):
        anat.Model.from_urdf_string(anat.anat_urdf(), tip="tool", lock={"joint6": math.nan})
    with pytest.raises(ValueError, match="`q6`"):
        anat.Model.anat(q6=math.inf)
    with pytest.raises(ValueError, match="`gravity`"):
        anat.Model.anat().with_gravity([0, 0, math.nan])
    with pytest.raises(TypeError):
        anat.Model.from_urdf_string(anat.anat_urdf(), tip="tool", lock={"joint6": "a"})


@pytest.mark.parametrize("cls", [anat.HierarchicalController, anat.PdGravityController,
                                 anat.ComputedTorqueController, anat.SlotineLiController])
def test_controller_errors(m: anat.Model, cls) -> None:
    kp, kd = [1.0] * 5, [1.0] * 5
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="`kp`"):
            cls(m, [1, 1, bad, 1, 1], kd)
        with pytest.raises(ValueError, match="`kd`"):
            cls(m, kp, [1, 1, 1, bad, 1])
    with pytest.raises(ValueError, match="`kp` has length 4"):
        cls(m, [1.0] * 4, kd)
    with pytest.raises(ValueError, match=r"`kd`\[0\] is not finite"):
        cls(m, kp, [math.nan] + [1.0] * 4)
    ctl = cls(m, kp, kd)
    for k, name in enumerate(["q", "v", "q_d", "v_d", "a_d"]):
        args = [Z5] * 5
        args[k] = [0.0] * 6
        with pytest.raises(ValueError, match=f"`{name}` has length 6"):
            ctl.torque(*args)
        args[k] = [math.nan] * 5
        with pytest.raises(ValueError, match=rf"`{name}`\[0\] is not finite"):
            ctl.update(*args)
    with pytest.raises(TypeError):
        cls("not a model", kp, kd)


def test_robust_errors(m: anat.Model) -> None:
    kp, kd = [1.0] * 5, [1.0] * 5
    with pytest.raises(ValueError, match="robust_phi"):
        anat.HierarchicalController(m, kp, kd, robust_k=[1.0] * 5)
    with pytest.raises(ValueError, match="robust phi"):
        anat.HierarchicalController(m, kp, kd, robust_k=[1.0] * 5, robust_phi=[0.0] * 5)
    with pytest.raises(ValueError, match="robust k"):
        anat.HierarchicalController(m, kp, kd, robust_k=[-1.0] * 5, robust_phi=[1.0] * 5)


def test_simulate_errors(m: anat.Model) -> None:
    with pytest.raises(ValueError, match="unknown control law `nope`"):
        anat.simulate(controller="nope")
    with pytest.raises(ValueError, match="unknown preset 'nope'"):
        anat.simulate(preset="nope")
    with pytest.raises(ValueError, match="unknown trajectory 'nope'"):
        anat.simulate(trajectory="nope")
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['nope'\]"):
        anat.simulate(nope=1)
    with pytest.raises(ValueError, match="`kp`"):
        anat.simulate(kp=[1.0, 1.0, -1.0, 1.0, 1.0], kd=[1.0] * 5)
    with pytest.raises(ValueError, match="`kp` has length 3"):
        anat.simulate(kp=[1.0] * 3, kd=[1.0] * 5)
    with pytest.raises(ValueError, match="`q0`"):
        anat.simulate(q0=[0.0, 0.4, math.nan, 0.5, 0.4])
    with pytest.raises(ValueError, match="plant_dt"):
        anat.simulate(plant_dt=-1.0)
    with pytest.raises(ValueError, match="control_dt / plant_dt"):
        anat.simulate(plant_dt=3e-4)
    with pytest.raises(ValueError, match="`laps`"):
        anat.simulate(laps=0)
    with pytest.raises(ValueError, match="`counts_per_rev`"):
        anat.simulate(counts_per_rev=-5.0)
    with pytest.raises(ValueError, match="unreachable|exceeds its limit"):
        anat.simulate(trajectory=[[0.5, 0.2, 0.2], [5.0, 0.0, 0.2]], edge_time=20.0, preset="ideal")
    with pytest.raises(ValueError, match=r"`trajectory\[1\]` has length 2"):
        anat.simulate(trajectory=[[0.5, 0.2, 0.2], [0.5, 0.0]])
    ur5 = anat.Model.from_urdf(URDF_DIR / "ur5.urdf", tip="tool0")
    with pytest.raises(ValueError, match="`kp` has length 5, expected 6"):
        anat.simulate(model=ur5, kp=[1.0] * 5, kd=[1.0] * 5)
    with pytest.raises(ValueError, match="`kp` and `kd` are required"):
        anat.simulate(model=ur5, trajectory=[[0.4, 0.1, 0.4], [0.4, 0.0, 0.4]])
    ctl6 = anat.PdGravityController(ur5, [1.0] * 6, [1.0] * 6)
    with pytest.raises(ValueError, match="6-DOF"):
        anat.simulate(controller=ctl6)


def test_no_crash_on_hostile_input(tmp_path: Path) -> None:
    """Garbage in every argument of every call, in a child interpreter: it must
    end normally (exit 0) whatever it raises."""
    script = textwrap.dedent(
        """
        import itertools, math, numpy as np, anat
        m = anat.Model.anat()
        c = anat.Model.from_urdf_string(anat.anat_urdf(), tip="tool", mimic="coupled")
        junk = [None, 1, 1.5, "x", b"x", [], [1], [math.nan] * 5, [1e308] * 5, [-1e308] * 5,
                np.zeros((5, 5)), np.zeros(5, dtype=complex), np.array(["a"] * 5), {}, object(),
                [[1, 2]] * 5, np.full(5, np.inf), list(range(10**4))]
        calls = [m.rnea, m.mass_matrix, m.coriolis_matrix, m.gravity_torque, m.forward_dynamics,
                 m.tip_pose, m.jacobian, m.modified_rnea, m.with_gravity,
                 anat.Model.from_urdf, anat.Model.from_urdf_string, anat.Model.anat,
                 c.rnea, c.mass_matrix, c.forward_dynamics, c.tip_pose, c.jacobian, c.full_positions]
        n = 0
        for f in calls:
            for k in range(0, 5):
                for args in itertools.product(junk, repeat=min(k, 2)):
                    args = list(args) + [[0.0] * 5] * (k - len(args))
                    try:
                        f(*args)
                    except Exception:
                        pass
                    n += 1
        for cls in (anat.HierarchicalController, anat.SlotineLiController):
            for a, b in itertools.product(junk, repeat=2):
                try:
                    cls(m, a, b)
                except Exception:
                    pass
                n += 1
        for kw in ({"q0": [1e9] * 5}, {"plant_dt": 1e-300}, {"mismatch": 1e300}, {"torque_noise": 1e300},
                   {"trajectory": np.zeros((3, 3))}, {"trajectory": [[1e300] * 3] * 2}, {"laps": 10**12},
                   {"seed": -1}, {"controller": 3}, {"model": 3}, {"kp": [1e300] * 5, "kd": [1e-300] * 5}):
            try:
                anat.simulate(preset="ideal", **kw)
            except Exception:
                pass
            n += 1
        print("calls", n)
        """
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "calls" in r.stdout
    assert "panicked" not in r.stderr, r.stderr[-2000:]
