"""Model.rnea_derivatives / Model.forward_dynamics_derivatives against
Pinocchio's computeRNEADerivatives / computeABADerivatives (rigid body and
armature, no friction) at seeded random states, on every sample robot."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import anat
from conftest import Case, close

SAMPLES = 10


def sym(m: np.ndarray) -> np.ndarray:
    return np.triu(m) + np.triu(m, 1).T


def test_rnea_derivatives(case: Case, rng: np.random.Generator) -> None:
    d = case.pin_model.createData()
    n = case.model.dof
    for _ in range(SAMPLES):
        q, v, a, _ = case.random_state(rng)
        dq, dv, da = case.model.rnea_derivatives(q, v, a)
        assert dq.shape == dv.shape == da.shape == (n, n)
        rq, rv, ra = pin.computeRNEADerivatives(case.pin_model, d, case.to_pin_q(q), v, a)
        assert close(dq, rq)
        assert close(dv, rv)
        assert close(da, sym(ra))


def test_forward_dynamics_derivatives(case: Case, rng: np.random.Generator) -> None:
    d = case.pin_model.createData()
    for _ in range(SAMPLES):
        q, v, _, tau = case.random_state(rng)
        dq, dv, dtau = case.model.forward_dynamics_derivatives(q, v, tau)
        rq, rv, rt = pin.computeABADerivatives(case.pin_model, d, case.to_pin_q(q), v, tau)
        assert close(dq, rq)
        assert close(dv, rv)
        assert close(dtau, sym(rt))


def test_derivatives_check_their_input() -> None:
    m = anat.Model.anat()
    with pytest.raises(ValueError):
        m.rnea_derivatives([0.0] * 4, [0.0] * 5, [0.0] * 5)
    with pytest.raises(ValueError):
        m.forward_dynamics_derivatives([0.0] * 5, [float("nan")] + [0.0] * 4, [0.0] * 5)
