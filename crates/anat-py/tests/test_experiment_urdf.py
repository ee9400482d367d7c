"""A URDF that carries its experiment (``<anat:experiment>``: tip, locks, rest
posture, gains): ``Model.from_urdf_string`` reads it into the model, and
``simulate`` and the controllers take it as their defaults."""

from __future__ import annotations

import numpy as np

import anat

EXPERIMENT = (
    '<anat:experiment tip="tool" rest="0.01 0.35 0.5 0.45 0.4">'
    '<anat:lock joint="joint6" position="0.1"/><anat:lock joint="joint7" position="0"/>'
    '<anat:gains kp="90 30 20 25 20" kd="90 1.8 2 4 4"/></anat:experiment>'
)


def carrying() -> anat.Model:
    text = anat.anat_urdf().replace('<robot name="anat"', '<robot name="anat" xmlns:anat="urn:anat:experiment"', 1)
    i = text.index("<link")
    arm = anat.Model.anat()
    return anat.Model.from_urdf_string(text[:i] + EXPERIMENT + text[i:],
                                       armature=dict(zip(arm.joint_names, arm.armature)))


def test_the_model_carries_the_experiment() -> None:
    m = carrying()
    assert m.dof == 5 and m.tip == "tool"
    assert m.locked == {"joint6": 0.1, "joint7": 0.0}
    assert np.array_equal(m.q_rest, [0.01, 0.35, 0.5, 0.45, 0.4])
    kp, kd = m.gains
    assert np.array_equal(kp, [90, 30, 20, 25, 20]) and np.array_equal(kd, [90, 1.8, 2, 4, 4])
    # The embedded ANAT: the paper's, by its name; its locks recorded.
    a = anat.Model.anat()
    assert a.locked == {"joint6": 0.0, "joint7": 0.0}
    assert np.array_equal(a.gains[0], [100, 35, 20, 25, 20])
    assert np.array_equal(a.q_rest, [0.0, 0.4, 0.5, 0.5, 0.4])


def test_simulate_and_the_controllers_use_it() -> None:
    m = carrying()
    kp, kd = m.gains
    carried = anat.simulate(model=m, controller="hierarchical", preset="ideal", laps=1)
    spelled = anat.simulate(model=m, controller="hierarchical", preset="ideal", laps=1,
                            kp=kp, kd=kd, q_rest=m.q_rest)
    assert np.array_equal(carried.q, spelled.q)
    assert np.array_equal(carried.info["kp"], kp)
    ctl = anat.HierarchicalController(m, *m.gains)
    k = len(carried.t) // 2
    args = (carried.q[k], carried.v[k], carried.q_d[k], carried.v_d[k], carried.a_d[k])
    assert np.allclose(ctl.torque(*args), carried.tau[k], rtol=1e-12, atol=1e-12)
    assert carried.metrics["ws_rms"] < 5e-5


def test_the_experiment_survives_pickling() -> None:
    import pickle

    m = carrying()
    p = pickle.loads(pickle.dumps(m))
    assert p == m
    assert p.locked == {"joint6": 0.1, "joint7": 0.0}
    assert np.array_equal(p.q_rest, [0.01, 0.35, 0.5, 0.45, 0.4])
    kp, kd = p.gains
    assert np.array_equal(kp, [90, 30, 20, 25, 20]) and np.array_equal(kd, [90, 1.8, 2, 4, 4])
    # Without its experiment the same bodies are another model.
    bare = anat.Model.from_urdf_string(anat.anat_urdf(), tip="tool", lock={"joint6": 0.1, "joint7": 0.0},
                                       armature=dict(zip(m.joint_names, m.armature)))
    assert bare != m
