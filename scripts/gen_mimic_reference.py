#!/usr/bin/env python3
"""Generate Pinocchio's coupled-mimic dynamics of the Panda with its hand as a
fixture: tests/data/reference/mimic_panda.json.

Run from the repository root:

    .venv/bin/python scripts/gen_mimic_reference.py [--samples N]

The model is `pinocchio.buildModelFromUrdf(tests/data/urdf/panda.urdf,
mimic=True)`: `panda_finger_joint2` mimics `panda_finger_joint1` (multiplier 1,
offset 0), so the 9 joints reduce to 8 coordinates. Pinocchio 4.1 has RNEA
and CRBA for mimic joints but no ABA, so forward dynamics is
`M_r^-1 (tau_r - nle_r)` from its CRBA and `nonLinearEffects`.

Per sample: q, v, a, tau (rnea), mass_matrix (crba, both triangles), ddq
(forward dynamics at (q, v, tau_fd)) with tau_fd, and the pose of the tip
frame `panda_hand_tcp` (4x4). Numbers at round-trip precision.

Aborts (non-zero exit) if Pinocchio's mimic model disagrees with the explicit
reduction of the 9-joint model (mimic=False) by the coupling matrix G:
tau_r = G^T rnea(G q_r, G v_r, G a_r), M_r = G^T M G (1e-12 relative).
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
import pinocchio as pin

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
URDF = "tests/data/urdf/panda.urdf"
TIP = "panda_hand_tcp"
OUT = "tests/data/reference/mimic_panda.json"


def vec(x) -> list:
    return [float(v) for v in np.asarray(x).ravel()]


def mat(m) -> list:
    return [vec(row) for row in np.asarray(m)]


def sym(m: np.ndarray) -> np.ndarray:
    return np.triu(m) + np.triu(m, 1).T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=6)
    args = ap.parse_args()
    path = os.path.join(ROOT, URDF)
    mm = pin.buildModelFromUrdf(path, mimic=True)
    full = pin.buildModelFromUrdf(path)
    assert mm.nv == 8 and full.nv == 9, (mm.nv, full.nv)
    dm, df = mm.createData(), full.createData()
    names = [mm.names[i] for i in range(1, mm.njoints)]
    # G: the 9 joints from the 8 coordinates (finger 2 = finger 1).
    g = np.zeros((9, 8))
    g[:8, :8] = np.eye(8)
    g[8, 7] = 1.0
    tip = mm.getFrameId(TIP)
    rng = np.random.default_rng(2026)
    lo, hi = mm.lowerPositionLimit, mm.upperPositionLimit
    samples = []
    for _ in range(args.samples):
        q = rng.uniform(lo, hi)
        v, a = rng.standard_normal(8), rng.standard_normal(8)
        tau = pin.rnea(mm, dm, q, v, a).copy()
        m = sym(pin.crba(mm, dm, q).copy())
        # The explicit reduction, independently of Pinocchio's mimic joint.
        qf, vf, af = g @ q, g @ v, g @ a
        tau_hand = g.T @ pin.rnea(full, df, qf, vf, af)
        m_hand = g.T @ sym(pin.crba(full, df, qf).copy()) @ g
        for what, x, y in (("rnea", tau, tau_hand), ("crba", m, m_hand)):
            err = np.max(np.abs(x - y)) / (1 + np.max(np.abs(y)))
            if err > 1e-12:
                raise SystemExit(f"Pinocchio mimic {what} differs from G^T(.)G by {err:.2e}")
        tau_fd = rng.standard_normal(8)
        nle = pin.nonLinearEffects(mm, dm, q, v).copy()
        ddq = np.linalg.solve(m, tau_fd - nle)
        pin.framesForwardKinematics(mm, dm, q)
        pose = dm.oMf[tip].homogeneous.copy()
        samples.append(
            {"q": vec(q), "v": vec(v), "a": vec(a), "tau": vec(tau), "mass_matrix": mat(m),
             "tau_fd": vec(tau_fd), "ddq": vec(ddq), "tip_pose": mat(pose)}
        )
    out = {
        "robot": "panda", "urdf": URDF, "tip": TIP, "mimic": "coupled",
        "pinocchio": pin.__version__, "joint_names": names,
        "coupling_matrix": mat(g), "samples": samples,
    }
    with open(os.path.join(ROOT, OUT), "w") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    print(f"wrote {OUT}: {len(samples)} samples, nv = {mm.nv} (of {full.nv} joints)")


if __name__ == "__main__":
    main()
