"""Unpickling: the functions ``Model`` and the controllers name in their
``__reduce__`` (module-level, so pickle finds them by name on any machine)."""

from __future__ import annotations

from typing import Any, Optional, Sequence

from . import _anat


def model(state: Any) -> _anat.Model:
    """A ``Model`` from ``Model._state()`` (its bodies, exact)."""
    return _anat.Model._from_state(state)


def controller(
    law: str,
    model: _anat.Model,
    kp: Sequence[float],
    kd: Sequence[float],
    robust_k: Optional[Sequence[float]],
    robust_phi: Optional[Sequence[float]],
) -> _anat.Controller:
    """A controller of law ``law`` (``Controller.name``) on ``model``."""
    if law in ("hierarchical", "hierarchical_robust"):
        return _anat.HierarchicalController(model, kp, kd, robust_k, robust_phi)
    classes = {
        "pd_gravity": _anat.PdGravityController,
        "computed_torque": _anat.ComputedTorqueController,
        "slotine_li": _anat.SlotineLiController,
    }
    if law not in classes:
        raise ValueError(f"cannot unpickle a controller of unknown law {law!r}")
    return classes[law](model, kp, kd)
