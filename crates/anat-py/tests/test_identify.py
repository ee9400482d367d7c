"""Identification from Python: the regressor against Pinocchio's joint-torque
regressor (inertial columns) and against RNEA plus friction (all columns), and
``anat.identify`` on torques of a perturbed ANAT (tests/data/urdf/
anat_perturbed.urdf) recovering a model that predicts held-out torques."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import anat
from conftest import ROOT, Case, close

SAMPLES = 15
V_EPS = 1e-3


def test_regressor_matches_pinocchio_and_rnea(case: Case, rng: np.random.Generator) -> None:
    m, pm = case.model, case.pin_model
    n = m.dof
    d = pm.createData()
    pi = m.parameters()
    assert pi.shape == (13 * n,)
    # π's inertial part is Pinocchio's dynamic parameters, body by body.
    pin_pi = np.concatenate([pm.inertias[i].toDynamicParameters() for i in range(1, pm.njoints)])
    assert close(pi[: 10 * n], pin_pi)
    for _ in range(SAMPLES):
        q, v, a, _ = case.random_state(rng)
        y = m.regressor(q, v, a)
        assert y.shape == (n, 13 * n)
        ypin = pin.computeJointTorqueRegressor(pm, d, case.to_pin_q(q), v, a)
        assert close(y[:, : 10 * n], ypin)
        # Whole regressor times π: RNEA (with armature) plus viscous and smooth Coulomb.
        tau = m.rnea(q, v, a) + m.damping * v + m.coulomb * np.tanh(v / V_EPS)
        assert close(y @ pi, tau)


def test_regressor_rejects_bad_input() -> None:
    m = anat.Model.anat()
    with pytest.raises(ValueError, match="v_eps"):
        m.regressor(np.zeros(5), np.zeros(5), np.zeros(5), v_eps=0.0)
    with pytest.raises(ValueError):
        m.regressor(np.zeros(4), np.zeros(5), np.zeros(5))


def plant_torque(plant: anat.Model, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The plant's torques along a trajectory, from Pinocchio-checked RNEA plus friction."""
    return np.array([plant.rnea(q[k], v[k], a[k]) + plant.damping * v[k] + plant.coulomb * np.tanh(v[k] / V_EPS)
                     for k in range(len(q))])


def test_identify_recovers_a_perturbed_anat() -> None:
    nominal = anat.Model.anat()
    plant = anat.Model.from_urdf(ROOT / "tests/data/urdf/anat_perturbed.urdf", tip="tool",
                                 lock={"joint6": 0.0, "joint7": 0.0})
    exc = anat.excitation(nominal, period=8.0, periods=3, dt=0.002)
    assert exc["q"].shape == (len(exc["t"]), 5) and exc["condition"] < 100
    # At rest at the start and after each period.
    assert np.allclose(exc["v"][0], 0, atol=1e-12) and np.allclose(exc["v"][4000], 0, atol=1e-9)
    tau = plant_torque(plant, exc["q"], exc["v"], exc["a"])
    # Exact positions and torques: no filtering needed (cut-off near Nyquist).
    id_ = anat.identify(nominal, 0.002, exc["q"], tau, period=8.0, cutoff_hz=200.0,
                        parallel_cutoff_hz=None, decimate=2)
    table, model = id_["table"], id_["model"]
    assert isinstance(model, anat.Model) and model.dof == 5
    assert {"name", "combination", "value", "std", "rel_std_percent", "consistent_value"} <= set(table[0])
    # Held out: another excitation; identified torques within 1 % of the plant's RMS per joint.
    held = anat.excitation(nominal, period=8.0, dt=0.01, seed=5)
    want = plant_torque(plant, held["q"], held["v"], held["a"])
    got = plant_torque(model, held["q"], held["v"], held["a"])
    err = np.sqrt(np.mean((got - want) ** 2, axis=0)) / np.sqrt(np.mean(want**2, axis=0))
    assert np.all(err < 0.01), err
    nom = plant_torque(nominal, held["q"], held["v"], held["a"])
    assert np.all(np.sqrt(np.mean((nom - want) ** 2, axis=0)) / np.sqrt(np.mean(want**2, axis=0)) > err)


def test_identify_names_bad_logs() -> None:
    m = anat.Model.anat()
    q = np.zeros((4000, 5))
    tau = np.zeros((4000, 5))
    q[10, 2] = np.nan
    with pytest.raises(ValueError, match=r"`q`\[10, 2\] is nan"):
        anat.identify(m, 0.001, q, tau)
    with pytest.raises(ValueError, match=r"shape \(k, 5\)"):
        anat.identify(m, 0.001, np.zeros((10, 4)), tau)
    q[10, 2] = 0.0
    with pytest.raises(ValueError, match="poor excitation"):
        anat.identify(m, 0.001, q + [0, 0.4, 0.5, 0.5, 0.4], tau + [40, 0, 0, 0, 0])


def test_base_parameters_reproduce_the_torque(rng: np.random.Generator) -> None:
    """Y π = Y[:, base] (P π) at any state: the regrouping loses nothing."""
    m = anat.Model.anat()
    b = anat.base_parameters(m)
    p, cols = b["projection"], b["columns"]
    assert p.shape == (len(b["names"]), 65) and len(b["combinations"]) == len(cols)
    # Joint 1 is a vertical lift: only the total mass acts on it (hand reasoning).
    assert b["names"][0] == "m_1" and b["combinations"][0] == "m_1 + m_2 + m_3 + m_4 + m_5"
    pi = m.parameters()
    for _ in range(10):
        q = rng.uniform(-1, 1, 5) * [0.1, 2, 2, 2, 2]
        v, a = rng.normal(size=5), rng.normal(size=5)
        y = m.regressor(q, v, a)
        assert close(y[:, cols] @ (p @ pi), y @ pi)
