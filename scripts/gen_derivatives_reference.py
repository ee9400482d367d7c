#!/usr/bin/env python3
"""Generate Pinocchio's dynamics derivatives as fixtures in tests/data/reference/.

Run from the repository root:

    .venv/bin/python scripts/gen_derivatives_reference.py [--samples N] [robots...]

Writes tests/data/reference/derivatives_{panda,ur5,anat}.json. The models are
the ones of scripts/gen_reference.py (same URDFs, tip, locked joints, gravity;
its `build` is imported, not copied), with an armature added (Pinocchio's
`model.armature`, recorded in the file) so that it is compared too. Damping and
Coulomb friction are not in Pinocchio's RNEA/ABA, so not in these fixtures; the
Rust tests check them by finite differences.

Per sample: q, v, a, tau and
    computeRNEADerivatives(q, v, a) -> dtau_dq, dtau_dv   (dtau_da = M: not stored,
                                                           the CRBA fixtures have it)
    computeABADerivatives(q, v, tau) -> ddq, ddq_dq, ddq_dv, minv (= ddq_dtau)
Matrices are row-major lists of rows, numbers rounded to 15 significant digits
(keeps the files small; far below the 1e-9 the tests ask).

Aborts (non-zero exit) if Pinocchio disagrees with itself: its derivatives vs
central finite differences of rnea / aba (1e-6 relative), ddq_dx = -Minv dtau_dx
at (q, v, aba(q, v, tau)), and Minv M = 1.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import pinocchio as pin

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import gen_reference as ref  # noqa: E402

ROBOTS = ["panda", "ur5", "anat"]
SEEDS = {"panda": 2001, "ur5": 2002, "anat": 2003}
H = 1e-6


def armature(n: int) -> np.ndarray:
    """A reflected-rotor inertia per joint, increasing along the chain [kg m^2 or kg]."""
    return 0.01 * np.arange(1, n + 1)


def rounded(x) -> float:
    return float(f"{float(x):.15g}")


def rmat(m: np.ndarray) -> list:
    return [[rounded(x) for x in row] for row in np.asarray(m)]


def rvec(v: np.ndarray) -> list:
    return [rounded(x) for x in np.asarray(v).ravel()]


def central(f, x: np.ndarray) -> np.ndarray:
    cols = []
    for k in range(len(x)):
        e = np.zeros(len(x))
        e[k] = H
        cols.append((f(x + e) - f(x - e)) / (2 * H))
    return np.column_stack(cols)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / max(1.0, np.linalg.norm(b)))


def generate(robot: str, nsamples: int) -> tuple[dict, dict]:
    model, urdf, tip, locked = ref.build(robot)
    n = model.nv
    ref.check(model.nq == n, f"{robot}: nq != nv")
    model.armature = armature(n)
    data = model.createData()
    rng = np.random.default_rng(SEEDS[robot])
    stats = {"fd": 0.0, "minv": 0.0, "chain": 0.0}
    samples = []
    for _ in range(nsamples):
        q = ref.sample_q(model, rng)
        v = rng.standard_normal(n)
        a = rng.standard_normal(n)
        tau = rng.standard_normal(n)
        dq, dv, _ = (x.copy() for x in pin.computeRNEADerivatives(model, data, q, v, a))
        fdq = central(lambda x: pin.rnea(model, data, x, v, a).copy(), q)
        fdv = central(lambda x: pin.rnea(model, data, q, x, a).copy(), v)
        stats["fd"] = max(stats["fd"], rel(dq, fdq), rel(dv, fdv))

        aq, av, minv = (x.copy() for x in pin.computeABADerivatives(model, data, q, v, tau))
        minv = np.triu(minv) + np.triu(minv, 1).T
        ddq = pin.aba(model, data, q, v, tau).copy().ravel()
        faq = central(lambda x: pin.aba(model, data, x, v, tau).copy().ravel(), q)
        fav = central(lambda x: pin.aba(model, data, q, x, tau).copy().ravel(), v)
        stats["fd"] = max(stats["fd"], rel(aq, faq), rel(av, fav))
        # Same state: the chain rule through rnea at (q, v, ddq).
        rq, rv, rm = (x.copy() for x in pin.computeRNEADerivatives(model, data, q, v, ddq))
        rm = np.triu(rm) + np.triu(rm, 1).T
        stats["chain"] = max(stats["chain"], rel(aq, -minv @ rq), rel(av, -minv @ rv))
        stats["minv"] = max(stats["minv"], float(np.max(np.abs(minv @ rm - np.eye(n)))))
        samples.append(
            {
                "q": rvec(q),
                "v": rvec(v),
                "a": rvec(a),
                "tau": rvec(tau),
                "dtau_dq": rmat(dq),
                "dtau_dv": rmat(dv),
                "ddq": rvec(ddq),
                "ddq_dq": rmat(aq),
                "ddq_dv": rmat(av),
                "minv": rmat(minv),
            }
        )
    ref.check(stats["fd"] < 1e-6, f"{robot}: derivatives vs finite differences {stats['fd']:.2e}")
    ref.check(stats["chain"] < 1e-9, f"{robot}: ddq_dx != -Minv dtau_dx ({stats['chain']:.2e})")
    ref.check(stats["minv"] < 1e-9, f"{robot}: Minv M != 1 ({stats['minv']:.2e})")
    out = {
        "robot": robot,
        "pinocchio": pin.__version__,
        "urdf": urdf,
        "tip": tip,
        "locked": {k: float(x) for k, x in locked.items()},
        "gravity": ref.GRAVITY,
        "armature": rvec(model.armature),
        "samples": samples,
    }
    return out, stats


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=24)
    ap.add_argument("robots", nargs="*", default=ROBOTS)
    args = ap.parse_args()
    outdir = os.path.join(ref.ROOT, "tests", "data", "reference")
    os.makedirs(outdir, exist_ok=True)
    try:
        for robot in args.robots:
            fixture, st = generate(robot, args.samples)
            path = os.path.join(outdir, f"derivatives_{robot}.json")
            with open(path, "w") as f:
                json.dump(fixture, f, separators=(",", ":"))
                f.write("\n")
            print(
                f"{robot}: {len(fixture['samples'])} samples, fd={st['fd']:.2e} "
                f"chain={st['chain']:.2e} minv={st['minv']:.2e}; "
                f"wrote {os.path.relpath(path, ref.ROOT)} ({os.path.getsize(path) / 1e3:.0f} kB)"
            )
    except ref.CheckError as e:
        print(f"CHECK FAILED: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
