"""Time of one hierarchical control step and of one RNEA against trunk DOF.

Reads criterion's raw samples of `cargo bench --bench trunk`
(target/criterion/<group>/<function>/new/sample.json) and plots, per benchmark,
the fastest sample's time per iteration: on a machine shared with other work
that is the sample least disturbed, where the mean and the median move with
the load. Writes docs/figures/trunk_cost.png. Run from the repository root:

    taskset -c 1 cargo bench --bench trunk -- --measurement-time 2 --warm-up-time 1
    .venv/bin/python benches/plot_trunk.py   # any Python with matplotlib
"""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CRITERION = ROOT / "target" / "criterion"
KS = [3, 5, 10, 20, 30]
SERIES = [
    ("control/hierarchical_trunk{k}", "hierarchical, O(N) (default)", "C0", "o-"),
    ("control/hierarchical_shared_prefix_trunk{k}", "hierarchical, shared prefix", "C1", "s--"),
    ("rnea/trunk{k}", "RNEA", "C2", "^-"),
]


def fastest_ns(rel: str) -> float:
    path = CRITERION / rel / "new" / "sample.json"
    try:
        s = json.loads(path.read_text())
    except FileNotFoundError:
        sys.exit(f"{path}: missing; run `cargo bench --bench trunk` first")
    return min(t / n for t, n in zip(s["times"], s["iters"]))


def main() -> None:
    data = {label: [fastest_ns(rel.format(k=k)) for k in KS] for rel, label, _, _ in SERIES}
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for rel, label, color, style in SERIES:
        ax.plot(KS, [t / 1e3 for t in data[label]], style, color=color, label=label)
    ax.set_xlabel("trunk DOF k")
    ax.set_ylabel("time per call [µs]")
    ax.set_yscale("log")
    ax.set_xticks(KS)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title("one call")
    lin, rnea = data[SERIES[0][1]], data[SERIES[2][1]]
    ax2.plot(KS, [t / k for t, k in zip(lin, KS)], "o-", color="C0", label="hierarchical O(N) per DOF [ns]")
    ax2.plot(KS, [t / k for t, k in zip(rnea, KS)], "^-", color="C2", label="RNEA per DOF [ns]")
    ax2.set_xlabel("trunk DOF k")
    ax2.set_ylabel("time per DOF [ns]")
    ax2.set_ylim(0, 1.15 * max(t / k for t, k in zip(lin, KS)))
    ax2.set_xticks(KS)
    ax2.grid(True, alpha=0.3)
    for k, a, b in zip(KS, lin, rnea):
        ax2.annotate(f"{a / b:.1f}×", (k, a / k), textcoords="offset points", xytext=(0, 6), ha="center", fontsize=8)
    ax2.legend(loc="lower right")
    ax2.set_title("per DOF (labels: hierarchical / RNEA)")
    fig.suptitle("ANAT trunks: fastest criterion sample, one core")
    fig.tight_layout()
    out = ROOT / "docs" / "figures" / "trunk_cost.png"
    fig.savefig(out, dpi=120)
    for label, ts in data.items():
        print(f"{label:32s}", "  ".join(f"k={k}: {t:8.1f} ns" for k, t in zip(KS, ts)))
    print(out)


if __name__ == "__main__":
    main()
