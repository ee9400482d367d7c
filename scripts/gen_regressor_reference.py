#!/usr/bin/env python3
"""Generate the Pinocchio joint-torque regressor fixtures in tests/data/reference/.

Run from the repository root (same venv as scripts/gen_reference.py):

    .venv/bin/python scripts/gen_regressor_reference.py

Writes tests/data/reference/regressor_{panda,ur5,anat}.json: the models are the
ones of gen_reference.py (same URDFs, locked joints, gravity), loaded with its
helpers. Layout:

    robot, urdf, tip, locked, gravity, joint_names,
    params:  per body (joint order) Pinocchio's Inertia::toDynamicParameters()
             [m, mc_x, mc_y, mc_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]
             (inertia about the body frame origin, body axes),
    samples: [{q, v, a, regressor (n x 10 n, row = joint), rnea}].

Aborts (non-zero exit) unless regressor @ params == rnea for every sample
(relative 1e-10), so the fixture is self-consistent.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import pinocchio as pin

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gen_reference import ROOT, CheckError, build, check, mat, sample_q, vec  # noqa: E402

ROBOTS = ["panda", "ur5", "anat"]
SEEDS = {"panda": 2001, "ur5": 2002, "anat": 2003}


def generate(robot: str, nsamples: int) -> dict:
    model, urdf, tip, locked = build(robot)
    data = model.createData()
    n = model.nv
    check(model.nq == n, f"{robot}: nq != nv")
    rng = np.random.default_rng(SEEDS[robot])
    params = [vec(model.inertias[j].toDynamicParameters()) for j in range(1, model.njoints)]
    pi = np.concatenate([np.array(p) for p in params])
    worst = 0.0
    samples = []
    for _ in range(nsamples):
        q = sample_q(model, rng)
        v = rng.standard_normal(n)
        a = rng.standard_normal(n)
        y = pin.computeJointTorqueRegressor(model, data, q, v, a).copy()
        check(y.shape == (n, 10 * n), f"{robot}: regressor shape {y.shape}")
        tau = pin.rnea(model, data, q, v, a).copy()
        worst = max(worst, float(np.max(np.abs(y @ pi - tau)) / (1.0 + np.max(np.abs(tau)))))
        samples.append({"q": vec(q), "v": vec(v), "a": vec(a), "regressor": mat(y), "rnea": vec(tau)})
    check(worst < 1e-10, f"{robot}: regressor @ params != rnea (rel err {worst:.3e})")
    print(f"{robot}: n={n} samples={nsamples} Y pi vs rnea rel err {worst:.2e}")
    return {
        "robot": robot,
        "urdf": urdf,
        "tip": tip,
        "locked": {k: float(v) for k, v in locked.items()},
        "gravity": [float(g) for g in model.gravity.linear],
        "joint_names": [model.names[j] for j in range(1, model.njoints)],
        "params": params,
        "samples": samples,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=24)
    ap.add_argument("robots", nargs="*", default=ROBOTS)
    args = ap.parse_args()
    outdir = os.path.join(ROOT, "tests", "data", "reference")
    try:
        for robot in args.robots:
            fixture = generate(robot, args.samples)
            path = os.path.join(outdir, f"regressor_{robot}.json")
            with open(path, "w") as f:
                json.dump(fixture, f, separators=(",", ":"))
                f.write("\n")
            print(f"  wrote {os.path.relpath(path, ROOT)} ({os.path.getsize(path) / 1e3:.0f} kB)")
    except CheckError as e:
        print(f"CHECK FAILED: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
