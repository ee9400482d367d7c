"""Paper-style figures of a ``SimulationResult`` (matplotlib, no pyplot state:
works headless with any backend)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from . import SimulationResult


def _figure(**kw: Any) -> Any:
    try:
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("plotting needs matplotlib: pip install 'anat[plot]'") from e
    return Figure(**kw)


def _units(types: list[str]) -> list[str]:
    return ["m" if t == "prismatic" else "rad" for t in types]


def plot_result(
    res: "SimulationResult", directory: Optional[str] = None, prefix: str = "", dpi: int = 120
) -> dict[str, Any]:
    t = res.t
    n = res.q.shape[1]
    names = list(res.info.get("joint_names", [f"q{i + 1}" for i in range(n)]))
    units = _units(list(res.info.get("joint_types", ["revolute"] * n)))
    title = f"{res.info['controller']} ({res.info['preset']})"
    figs: dict[str, Any] = {}

    # Fig. 5: joint space tracking.
    fig = _figure(figsize=(8, 1.9 * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        ax.plot(t, res.q_d[:, i], "--", lw=1.2, label="desired")
        ax.plot(t, res.q[:, i], lw=1.0, label="measured")
        ax.set_ylabel(f"{names[i]} [{units[i]}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Joint space tracking: {title}")
    figs["joints"] = fig

    # Fig. 6: joint tracking errors.
    fig = _figure(figsize=(8, 1.9 * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    err = res.q_d - res.q
    for i, ax in enumerate(axes):
        scale, u = (1e3, "mm") if units[i] == "m" else (1e3, "mrad")
        ax.plot(t, err[:, i] * scale, lw=1.0)
        ax.set_ylabel(f"e{i + 1} [{u}]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Joint tracking errors q_d - q: {title}")
    figs["joint_errors"] = fig

    # Fig. 7: workspace tracking (path in 3-D, coordinates, error norm).
    fig = _figure(figsize=(11, 7), layout="constrained")
    gs = fig.add_gridspec(4, 2, width_ratios=[1.2, 1.0])
    ax3 = fig.add_subplot(gs[:, 0], projection="3d")
    ax3.plot(res.x_d[:, 0], res.x_d[:, 1], res.x_d[:, 2], "--", lw=1.2, label="desired")
    ax3.plot(res.x[:, 0], res.x[:, 1], res.x[:, 2], lw=1.0, label="measured")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(loc="upper left", fontsize="small")
    for k, lab in enumerate("xyz"):
        ax = fig.add_subplot(gs[k, 1])
        ax.plot(t, res.x_d[:, k], "--", lw=1.2)
        ax.plot(t, res.x[:, k], lw=1.0)
        ax.set_ylabel(f"{lab} [m]")
        ax.grid(True, alpha=0.3)
    ax = fig.add_subplot(gs[3, 1])
    ax.plot(t, np.linalg.norm(res.x - res.x_d, axis=1) * 1e3, lw=1.0, color="C3")
    ax.set_ylabel("|x - x_d| [mm]")
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    m = res.metrics
    fig.suptitle(
        f"Workspace tracking: {title}; RMS {m['ws_rms'] * 1e3:.3f} mm, max {m['ws_max'] * 1e3:.3f} mm"
    )
    figs["workspace"] = fig

    # Torques.
    fig = _figure(figsize=(8, 1.9 * n), layout="constrained")
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        ax.plot(t, res.tau[:, i], lw=0.8)
        ax.set_ylabel(f"tau{i + 1} [{'N' if units[i] == 'm' else 'N m'}]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Commanded torques: {title}")
    figs["torques"] = fig

    if directory is not None:
        os.makedirs(directory, exist_ok=True)
        for name, f in figs.items():
            f.savefig(os.path.join(directory, f"{prefix}{name}.png"), dpi=dpi)
    return figs
