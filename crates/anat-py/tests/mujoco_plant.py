"""The ANAT as a MuJoCo model: an independent plant for the closed loop.

``anat_urdf()`` is compiled by MuJoCo's own URDF importer after three textual
edits: joints 6 and 7 become fixed (the 5-DOF experiment), visuals and
collisions are removed (no meshes, no contacts), and a ``<mujoco><compiler>``
tag keeps the URDF inertias exactly (no fusing, no balancing). Options: RK4,
timestep 1e-4 s, no contacts, no joint limits, damping and armature equal to
anat's model, gravity (0, 0, -9.81); the model's Coulomb friction as anat's
plant has it, ``coulomb * tanh(v / 1e-3)``, added as a passive force in every
RK4 stage (MuJoCo's own ``frictionloss`` is a constraint, another model).
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

import anat

COMPILER = (
    '<mujoco><compiler angle="radian" balanceinertia="false" discardvisual="true" '
    'fusestatic="false" inertiafromgeom="false" boundmass="0" boundinertia="0"/></mujoco>'
)


def anat_mjcf_source(q_locked: tuple[float, float] = (0.0, 0.0)) -> str:
    """The ANAT URDF edited for MuJoCo (joints 6, 7 fixed at 0)."""
    if q_locked != (0.0, 0.0):
        raise NotImplementedError("joints 6, 7 are fixed at 0 (a fixed URDF joint has no offset)")
    text = anat.anat_urdf()
    text = re.sub(r"<\?xml[^>]*\?>", "", text)
    for j in ("joint6", "joint7"):
        text, k = re.subn(rf'(<joint\s+name="{j}"\s+type=")(revolute|continuous)(")', r"\1fixed\3", text)
        assert k == 1, j
    text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    text = re.sub(r"<collision>.*?</collision>", "", text, flags=re.S)
    text = re.sub(r"(<robot[^>]*>)", r"\1" + COMPILER, text, count=1)
    return text


def build(model: anat.Model) -> tuple[Any, Any]:
    """MuJoCo (MjModel, MjData) of the 5-DOF ANAT, matched to ``model``."""
    import mujoco

    mj = mujoco.MjModel.from_xml_string(anat_mjcf_source())
    names = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(mj.njnt)]
    assert names == model.joint_names, names
    mj.opt.timestep = 1e-4
    mj.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    mj.opt.gravity[:] = (0.0, 0.0, -9.81)
    mj.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
    mj.dof_damping[:] = model.damping
    mj.dof_armature[:] = model.armature
    mj.dof_frictionloss[:] = 0.0
    mj.jnt_stiffness[:] = 0.0
    return mj, mujoco.MjData(mj)


def mass_matrix(mj: Any, d: Any, q: np.ndarray) -> np.ndarray:
    import mujoco

    d.qpos[:] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(mj, d)
    out = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, out)
    return out


def bias(mj: Any, d: Any, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """C(q, v) v + G(q) (MuJoCo's qfrc_bias)."""
    import mujoco

    d.qpos[:] = q
    d.qvel[:] = v
    mujoco.mj_forward(mj, d)
    return np.array(d.qfrc_bias)


def closed_loop(model: anat.Model, ctl: anat.Controller, ref: anat.SimulationResult,
                control_dt: float = 1e-3) -> dict[str, np.ndarray]:
    """Run ``ctl`` on the MuJoCo plant along ``ref``'s desired trajectory
    (q_d, v_d, a_d per control period), torque held over each period, exact
    sensing (the ``ideal`` preset). Returns t, q, v, x (tool), tau."""
    import mujoco as _mujoco

    mj, d = build(model)
    coulomb = np.asarray(model.coulomb)

    def smooth_coulomb(m: Any, data: Any) -> None:
        data.qfrc_passive[:] -= coulomb * np.tanh(data.qvel / 1e-3)

    _mujoco.set_mjcb_passive(smooth_coulomb)
    try:
        return _closed_loop(mj, d, ctl, ref, control_dt)
    finally:
        _mujoco.set_mjcb_passive(None)


def _closed_loop(mj: Any, d: Any, ctl: anat.Controller, ref: anat.SimulationResult,
                 control_dt: float) -> dict[str, np.ndarray]:
    import mujoco

    sub = int(round(control_dt / mj.opt.timestep))
    tool = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "tool")
    assert tool >= 0
    d.qpos[:] = ref.info["q0"]
    d.qvel[:] = 0.0
    mujoco.mj_forward(mj, d)
    k_steps = len(ref.t)
    q = np.zeros((k_steps, mj.nv))
    v = np.zeros_like(q)
    tau = np.zeros_like(q)
    x = np.zeros((k_steps, 3))
    for k in range(k_steps):
        q[k], v[k] = d.qpos, d.qvel
        mujoco.mj_kinematics(mj, d)
        x[k] = d.xpos[tool]
        tau[k] = ctl.torque(q[k], v[k], ref.q_d[k], ref.v_d[k], ref.a_d[k])
        d.qfrc_applied[:] = tau[k]
        mujoco.mj_step(mj, d, nstep=sub)
    return {"t": ref.t.copy(), "q": q, "v": v, "x": x, "tau": tau}
