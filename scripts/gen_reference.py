#!/usr/bin/env python3
"""Generate the Pinocchio reference fixtures in tests/data/reference/.

Run from the repository root:

    python3 -m venv .venv && .venv/bin/pip install pin example-robot-data numpy
    .venv/bin/python scripts/gen_reference.py

Writes tests/data/reference/{panda,ur5,anat,anat_q6}.json (layout documented in
tests/data/README.md).  Everything is deterministic (fixed numpy seed per robot).

Options:
    --samples N        samples per robot (default 250)
    --peer-dir DIR     also write, per robot, DIR/<robot>.model.txt (Pinocchio text
                       archive of the reduced model, `model.saveToText`) and
                       DIR/<robot>.states.txt (header "nq nv nstates tip_frame_id",
                       then the first 100 samples' q v a tau rnea aba, one sample
                       per line, whitespace separated) for the C++ peer bench.
    --peer-only        with --peer-dir: only write the peer files, not the JSON.

Aborts (non-zero exit) if any self-consistency check fails:
    rnea(q,v,a) == M a + C v + g,   rnea(q,v,aba(q,v,tau)) == tau,
    J̇v == classical acceleration of the tip at a = 0,
    and, for anat / anat_q6, the tip position == the paper's eq. (5).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np
import pinocchio as pin

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

ANAT_URDF = "crates/anat-core/models/anat.urdf"

# name -> (urdf path relative to repo root, tip frame, {locked joint: value})
ROBOTS = {
    "panda": (
        "tests/data/urdf/panda.urdf",
        # panda_hand_tcp is the tool centre point (fixed child of panda_hand,
        # 0.1034 m along its z axis): a better tool link than panda_hand itself.
        # panda_hand's pose is still in every sample's body_poses.
        "panda_hand_tcp",
        {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
    ),
    "ur5": ("tests/data/urdf/ur5.urdf", "tool0", {}),
    "anat": (ANAT_URDF, "tool", {"joint6": 0.0, "joint7": 0.0}),
    "anat_q6": (ANAT_URDF, "tool", {"joint6": 0.3, "joint7": -0.7}),
    # 36 DOF, for the peer bench of the dynamically sized path only (no JSON
    # fixture by default: it would be megabytes).
    "human": ("tests/data/urdf/human.urdf", "right_hand", {}),
}
#: Robots written as JSON fixtures when none are named.
FIXTURE_ROBOTS = ["panda", "ur5", "anat", "anat_q6"]

SEEDS = {"panda": 1001, "ur5": 1002, "anat": 1003, "anat_q6": 1004, "human": 1005}
GRAVITY = [0.0, 0.0, -9.81]
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

# Assumed ANAT geometry (docs/design.md), used by the independent eq. (5) check.
L1, L2, L, L3, L4 = 0.10, 0.30, 0.20, 0.12, 0.10


class CheckError(RuntimeError):
    pass


def check(cond: bool, what: str) -> None:
    if not cond:
        raise CheckError(what)


def set_joint_config(model: pin.Model, q: np.ndarray, jid: int, value: float) -> None:
    """Write the 1-DOF joint value `value` into configuration vector q."""
    j = model.joints[jid]
    if j.nq == 1:
        q[j.idx_q] = value
    elif j.nq == 2 and j.nv == 1:  # continuous (RUBZ etc.): (cos, sin)
        q[j.idx_q] = math.cos(value)
        q[j.idx_q + 1] = math.sin(value)
    else:
        raise CheckError(f"cannot lock joint {model.names[jid]} (nq={j.nq}, nv={j.nv})")


def build(robot: str) -> tuple[pin.Model, str, str, dict]:
    urdf, tip, locked = ROBOTS[robot]
    full = pin.buildModelFromUrdf(os.path.join(ROOT, urdf))
    full.gravity = pin.Motion(np.array(GRAVITY), np.zeros(3))
    if locked:
        qref = pin.neutral(full)
        ids = []
        for name, val in locked.items():
            check(full.existJointName(name), f"{robot}: no joint {name}")
            jid = full.getJointId(name)
            set_joint_config(full, qref, jid, val)
            ids.append(jid)
        model = pin.buildReducedModel(full, ids, qref)
    else:
        model = full
    model.gravity = pin.Motion(np.array(GRAVITY), np.zeros(3))
    check(model.existFrame(tip), f"{robot}: no frame {tip}")
    return model, urdf, tip, locked


def sample_q(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
    q = np.zeros(model.nq)
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        if j.nq == 1:
            lo = model.lowerPositionLimit[j.idx_q]
            hi = model.upperPositionLimit[j.idx_q]
            if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo > 1e10:
                lo, hi = -math.pi, math.pi
            q[j.idx_q] = rng.uniform(lo, hi)
        elif j.nq == 2 and j.nv == 1:
            th = rng.uniform(-math.pi, math.pi)
            q[j.idx_q], q[j.idx_q + 1] = math.cos(th), math.sin(th)
        else:
            raise CheckError(f"unsupported joint {model.names[jid]}")
    return q


def mat(m: np.ndarray) -> list:
    return [[float(x) for x in row] for row in np.asarray(m)]


def vec(v: np.ndarray) -> list:
    return [float(x) for x in np.asarray(v).ravel()]


def eq5(q: np.ndarray, q6: float) -> np.ndarray:
    q1, q2, q3, q4, q5 = q[:5]
    c = lambda a: math.cos(a)  # noqa: E731
    s = lambda a: math.sin(a)  # noqa: E731
    a2, a23, a234, a2345 = q2, q2 + q3, q2 + q3 + q4, q2 + q3 + q4 + q5
    x = L4 * c(a2345) * s(q6) + L3 * c(a2345) + L * (c(a234) + c(a23) + c(a2)) + L1
    y = L4 * s(a2345) * s(q6) + L3 * s(a2345) + L * (s(a234) + s(a23) + s(a2))
    z = -L4 * c(q6) + L2 + q1
    return np.array([x, y, z])


def generate(robot: str, nsamples: int) -> tuple[dict, pin.Model, dict]:
    model, urdf, tip, locked = build(robot)
    data = model.createData()
    n = model.nv
    check(model.nq == n, f"{robot}: nq != nv ({model.nq} vs {n}); fixture layout assumes nq == nv")
    tip_id = model.getFrameId(tip)
    body_frames = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    rng = np.random.default_rng(SEEDS[robot])

    stats = {"rnea": 0.0, "aba": 0.0, "jdot": 0.0, "jdot_ang": 0.0, "coriolis_skew": 0.0, "eq5": 0.0}
    samples = []
    for _ in range(nsamples):
        q = sample_q(model, rng)
        v = rng.standard_normal(n)
        a = rng.standard_normal(n)
        w = rng.standard_normal(n)
        tau = rng.standard_normal(n)

        tau_rnea = pin.rnea(model, data, q, v, a).copy()
        M = pin.crba(model, data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        M = 0.5 * (M + M.T)
        C = pin.computeCoriolisMatrix(model, data, q, v).copy()
        g = pin.computeGeneralizedGravity(model, data, q).copy()
        qdd = pin.aba(model, data, q, v, tau).copy()
        if qdd.ndim > 1:
            qdd = qdd.ravel()
        mrnea = M @ a + C @ w + g

        scale = 1.0 + np.max(np.abs(tau_rnea))
        e = np.max(np.abs(tau_rnea - (M @ a + C @ v + g))) / scale
        stats["rnea"] = max(stats["rnea"], e)
        e = np.max(np.abs(pin.rnea(model, data, q, v, qdd) - tau)) / (1.0 + np.max(np.abs(tau)))
        stats["aba"] = max(stats["aba"], e)
        # Christoffel consistency: Mdot - 2C skew-symmetric (Mdot by central differences)
        h = 1e-6
        Mp = pin.crba(model, data, pin.integrate(model, q, h * v)).copy()
        Mm = pin.crba(model, data, pin.integrate(model, q, -h * v)).copy()
        Mp, Mm = np.triu(Mp) + np.triu(Mp, 1).T, np.triu(Mm) + np.triu(Mm, 1).T
        N = (Mp - Mm) / (2 * h) - 2 * C
        stats["coriolis_skew"] = max(stats["coriolis_skew"], float(np.max(np.abs(N + N.T))) / (1.0 + np.max(np.abs(C))))

        # kinematics + frame quantities
        pin.forwardKinematics(model, data, q, v, np.zeros(n))
        pin.updateFramePlacements(model, data)
        tip_pose = data.oMf[tip_id].homogeneous.copy()
        body_poses = {name: mat(data.oMf[model.getFrameId(name)].homogeneous) for name in body_frames}
        acc0 = pin.getFrameClassicalAcceleration(model, data, tip_id, LWA)
        pin.computeJointJacobians(model, data, q)
        J = pin.getFrameJacobian(model, data, tip_id, LWA).copy()
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        Jdot = pin.getFrameJacobianTimeVariation(model, data, tip_id, LWA)
        jdot_v = Jdot @ v
        e = np.max(np.abs(jdot_v[:3] - acc0.linear)) / (1.0 + np.max(np.abs(jdot_v)))
        stats["jdot"] = max(stats["jdot"], e)
        stats["jdot_ang"] = max(stats["jdot_ang"], float(np.max(np.abs(jdot_v[3:] - acc0.angular))))

        if robot.startswith("anat"):
            q6 = locked["joint6"]
            stats["eq5"] = max(stats["eq5"], float(np.max(np.abs(tip_pose[:3, 3] - eq5(q, q6)))))

        samples.append(
            {
                "q": vec(q),
                "v": vec(v),
                "a": vec(a),
                "w": vec(w),
                "tau": vec(tau),
                "tip_pose": mat(tip_pose),
                "jacobian": mat(J),
                "jdot_v": vec(jdot_v),
                "rnea": vec(tau_rnea),
                "mass_matrix": mat(M),
                "coriolis_matrix": mat(C),
                "gravity_torque": vec(g),
                "mrnea": vec(mrnea),
                "aba": vec(qdd),
                "body_poses": body_poses,
            }
        )

    check(stats["rnea"] < 1e-9, f"{robot}: rnea != M a + C v + g (rel err {stats['rnea']:.3e})")
    check(stats["aba"] < 1e-9, f"{robot}: aba does not invert rnea (rel err {stats['aba']:.3e})")
    check(stats["coriolis_skew"] < 1e-6, f"{robot}: Mdot - 2C not skew (rel err {stats['coriolis_skew']:.3e})")
    check(stats["jdot"] < 1e-9, f"{robot}: Jdot v != classical acceleration (rel err {stats['jdot']:.3e})")
    if robot.startswith("anat"):
        check(stats["eq5"] < 1e-12, f"{robot}: tip position != eq. (5) (max err {stats['eq5']:.3e})")

    # per-joint parameters (active joints, model order)
    jn = [model.names[j] for j in range(1, model.njoints)]
    idx_v = [model.joints[j].idx_v for j in range(1, model.njoints)]
    idx_q = [model.joints[j].idx_q for j in range(1, model.njoints)]
    out = {
        "robot": robot,
        "urdf": urdf,
        "tip": tip,
        "locked": {k: float(v) for k, v in locked.items()},
        "gravity": GRAVITY,
        "joint_names": jn,
        "lower": [float(model.lowerPositionLimit[i]) for i in idx_q],
        "upper": [float(model.upperPositionLimit[i]) for i in idx_q],
        "effort": [float(model.effortLimit[i]) for i in idx_v],
        "velocity": [float(model.velocityLimit[i]) for i in idx_v],
        "damping": [float(model.damping[i]) for i in idx_v],
        "friction": [float(model.friction[i]) for i in idx_v],
        "samples": samples,
    }
    return out, model, stats


def write_peer_files(robot: str, model: pin.Model, fixture: dict, peer_dir: str, nstates: int = 100) -> None:
    os.makedirs(peer_dir, exist_ok=True)
    model.saveToText(os.path.join(peer_dir, f"{robot}.model.txt"))
    tip_id = model.getFrameId(fixture["tip"])
    with open(os.path.join(peer_dir, f"{robot}.states.txt"), "w") as f:
        ss = fixture["samples"][:nstates]
        # header: nq nv nstates tip_frame_id; then per sample: q v a tau, and the
        # reference rnea(q,v,a) and aba(q,v,tau) for the C++ side's sanity check.
        f.write(f"{model.nq} {model.nv} {len(ss)} {tip_id}\n")
        for s in ss:
            row = s["q"] + s["v"] + s["a"] + s["tau"] + s["rnea"] + s["aba"]
            f.write(" ".join(repr(x) for x in row) + "\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=250)
    ap.add_argument("--peer-dir", default=None)
    ap.add_argument("--peer-only", action="store_true")
    ap.add_argument("robots", nargs="*", default=FIXTURE_ROBOTS)
    args = ap.parse_args()

    outdir = os.path.join(ROOT, "tests", "data", "reference")
    os.makedirs(outdir, exist_ok=True)
    try:
        for robot in args.robots:
            fixture, model, st = generate(robot, args.samples)
            msg = (
                f"{robot}: n={model.nv} tip={fixture['tip']} samples={len(fixture['samples'])} "
                f"rnea-vs-MCg={st['rnea']:.2e} aba-inv={st['aba']:.2e} jdot-vs-acc(lin)={st['jdot']:.2e} "
                f"(ang {st['jdot_ang']:.2e}) Mdot-2C-skew={st['coriolis_skew']:.2e}"
            )
            if robot.startswith("anat"):
                msg += f" eq5-max-err={st['eq5']:.3e} m"
            print(msg)
            if not args.peer_only:
                path = os.path.join(outdir, f"{robot}.json")
                with open(path, "w") as f:
                    json.dump(fixture, f, separators=(",", ":"))
                    f.write("\n")
                print(f"  wrote {os.path.relpath(path, ROOT)} ({os.path.getsize(path) / 1e6:.2f} MB)")
            if args.peer_dir:
                write_peer_files(robot, model, fixture, args.peer_dir)
                print(f"  wrote peer files to {args.peer_dir}")
    except CheckError as e:
        print(f"CHECK FAILED: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
