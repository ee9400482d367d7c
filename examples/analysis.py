#!/usr/bin/env python3
"""The paper's experiment from Python, notebook style: run the hierarchical
sliding-mode law (eq. 24) on the simulated ANAT along the rectangle, draw the
paper's figures (Fig. 5 joint tracking, Fig. 6 joint errors, Fig. 7 workspace
tracking), then compare it with the baselines and under model mismatch.

    python examples/analysis.py [OUT_DIR]     # default: $ANAT_PY_OUT or out/py/

Needs `pip install ./crates/anat-py matplotlib` (or `anat[plot]`). Headless:
uses matplotlib's Agg backend and writes PNGs (and summary.csv) to OUT_DIR.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

import anat  # noqa: E402

CONTROLLERS = ["hierarchical", "hierarchical_robust", "slotine_li", "computed_torque", "pd_gravity"]
MISMATCH = [0.0, 0.1, 0.2, 0.4]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default=os.environ.get("ANAT_PY_OUT", os.path.join("out", "py")))
    args = ap.parse_args(argv)
    out = args.out
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()

    # %% 1. The model: the embedded 5-DOF ANAT (joints 6, 7 locked).
    model = anat.Model.anat()
    print(model)
    print(f"  total mass {model.total_mass:.2f} kg, damping F = {model.damping}")

    # %% 2. The experiment: the paper's gains, the realistic plant
    #       (encoders, filtered velocity, Coulomb friction, saturation, noise).
    res = anat.simulate(model, "hierarchical", "rectangle", "realistic")
    print(res)
    res.plot(out, prefix="fig_")  # fig_joints (Fig. 5), fig_joint_errors (Fig. 6), fig_workspace (Fig. 7)
    ideal = anat.simulate(model, "hierarchical", "rectangle", "ideal")
    print(ideal)
    ideal.plot(out, prefix="ideal_")

    # %% 3. The sliding variables S_i = q̃̇_i + γ_i q̃_i (eq. 12) of the experiment.
    fig = Figure(figsize=(8, 6), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(res.t, res.sliding[:, i], lw=0.7)
        ax.set_ylabel(f"S{i + 1}")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Sliding variables, hierarchical law (realistic plant)")
    fig.savefig(os.path.join(out, "sliding.png"), dpi=120)

    # %% 4. The baselines under the same conditions (runs in parallel threads:
    #       simulate releases the GIL).
    runs = anat.simulate_many([dict(controller=c, preset="realistic") for c in CONTROLLERS])
    rows: list[dict[str, Any]] = []
    for c, r in zip(CONTROLLERS, runs):
        m = r.metrics
        rows.append({"controller": c, "preset": "realistic", "mismatch": 0.0,
                     "ws_rms_mm": m["ws_rms"] * 1e3, "ws_max_mm": m["ws_max"] * 1e3,
                     "peak_tau_max": float(np.max(m["peak_tau"])), "tau_tv_sum": float(np.sum(m["tau_tv"]))})
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.subplots()
    xs = np.arange(len(CONTROLLERS))
    ax.bar(xs - 0.2, [r["ws_rms_mm"] for r in rows], 0.4, label="RMS")
    ax.bar(xs + 0.2, [r["ws_max_mm"] for r in rows], 0.4, label="max")
    ax.set_xticks(xs, CONTROLLERS, rotation=15)
    ax.set_ylabel("|x - x_d| [mm]")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title("Workspace tracking error by controller (realistic plant)")
    fig.savefig(os.path.join(out, "compare_controllers.png"), dpi=120)

    # %% 5. Model mismatch: the plant heavier than the controller's model.
    sweep: list[dict[str, Any]] = [
        dict(controller=c, preset="realistic", mismatch=mm) for c in ("hierarchical", "pd_gravity") for mm in MISMATCH
    ]
    sres = anat.simulate_many(sweep)
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    for c in ("hierarchical", "pd_gravity"):
        ys = [r.metrics["ws_rms"] * 1e3 for kw, r in zip(sweep, sres) if kw["controller"] == c]
        ax.plot(MISMATCH, ys, "o-", label=c)
    for kw, r in zip(sweep, sres):
        if kw["mismatch"] > 0:
            m = r.metrics
            rows.append({"controller": kw["controller"], "preset": "realistic", "mismatch": kw["mismatch"],
                         "ws_rms_mm": m["ws_rms"] * 1e3, "ws_max_mm": m["ws_max"] * 1e3,
                         "peak_tau_max": float(np.max(m["peak_tau"])), "tau_tv_sum": float(np.sum(m["tau_tv"]))})
    ax.set_xlabel("plant inertia mismatch (plant = (1 + m) x model)")
    ax.set_ylabel("RMS |x - x_d| [mm]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title("Robustness to model mismatch")
    fig.savefig(os.path.join(out, "mismatch.png"), dpi=120)

    # %% 6. Summary table.
    with open(os.path.join(out, "summary.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"\n{'controller':<22}{'mismatch':>9}{'RMS [mm]':>11}{'max [mm]':>11}{'peak |tau|':>12}")
    for row in rows:
        print(f"{row['controller']:<22}{row['mismatch']:>9.2f}{row['ws_rms_mm']:>11.4f}{row['ws_max_mm']:>11.4f}{row['peak_tau_max']:>12.3f}")
    print(f"\nwrote {len(os.listdir(out))} files to {out} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
