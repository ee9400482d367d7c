"""anat.sweep: the grid, one row per run with the metrics of `simulate`, failed
runs kept in their rows, the same table on a Dask cluster of two worker
processes as on local threads."""

from __future__ import annotations

import math

import numpy as np
import pytest

import anat

SMALL = dict(controllers=["hierarchical", "computed_torque"], levels=[0.0, 0.3], seeds=[1, 7],
             duration=0.15, progress=False)


def test_grid_rows_and_metrics() -> None:
    pd = pytest.importorskip("pandas")
    t = anat.sweep(gains=[1.0, 0.5], trajectories=["rectangle", "line"], **SMALL)
    assert isinstance(t, pd.DataFrame)
    assert len(t) == 2 * 2 * 2 * 2 * 2
    assert list(t.columns[:6]) == ["controller", "mismatch", "seed", "gain", "trajectory", "error"]
    assert (t["error"] == "").all()
    # Grid order: controllers x levels x seeds x gains x trajectories.
    assert list(t["controller"][:16]) == ["hierarchical"] * 16
    assert list(t["trajectory"][:4]) == ["rectangle", "line"] * 2
    assert list(t["gain"][:4]) == [1.0, 1.0, 0.5, 0.5]
    # A row is the run simulate makes with those parameters (gains scaled).
    row = t[(t.controller == "hierarchical") & (t.mismatch == 0.3) & (t.seed == 7)
            & (t.gain == 0.5) & (t.trajectory == "line")].iloc[0]
    kp, kd = anat.law_gains(anat.Model.anat(), "hierarchical")
    r = anat.simulate(controller="hierarchical", trajectory="line", mismatch=0.3, seed=7, duration=0.15,
                      kp=[0.5 * x for x in kp], kd=[0.5 * x for x in kd])
    assert row.ws_rms == r.metrics["ws_rms"] and row.ws_max == r.metrics["ws_max"]
    assert row.steps == r.metrics["steps"]
    for j in range(5):
        assert row[f"peak_tau_{j + 1}"] == r.metrics["peak_tau"][j]
        assert row[f"joint_rms_{j + 1}"] == r.metrics["joint_rms"][j]
    # Computed torque at gain 1 is the registry's (critically damped at 20 rad/s).
    ct = t[(t.controller == "computed_torque") & (t.mismatch == 0.0) & (t.seed == 1)
           & (t.gain == 1.0) & (t.trajectory == "rectangle")].iloc[0]
    r = anat.simulate(controller="computed_torque", seed=1, duration=0.15)
    assert ct.ws_rms == r.metrics["ws_rms"]
    # Seeds matter on the realistic plant (torque noise), mismatch too.
    a = t[(t.controller == "hierarchical") & (t.gain == 1.0) & (t.trajectory == "rectangle")]
    assert len(set(a.ws_rms)) == 4


def test_failed_run_is_a_row() -> None:
    far = np.array([[5.0, 5.0, 5.0], [6.0, 5.0, 5.0]])  # out of reach: the plan check fails
    t = anat.sweep(controllers=["pd_gravity"], levels=[0.0], trajectories=["rectangle", far],
                   duration=0.1, progress=False, as_pandas=False)
    assert isinstance(t, np.recarray) and len(t) == 2
    assert t.error[0] == "" and math.isfinite(t.ws_rms[0])
    assert t.trajectory[1] == "waypoints[1]" and t.error[1].startswith("ValueError")
    assert math.isnan(t.ws_rms[1]) and t.steps[1] == -1


def test_bad_grid() -> None:
    with pytest.raises(ValueError, match="grid dimensions"):
        anat.sweep(mismatch=0.1)
    with pytest.raises(ValueError, match="mismatch level -1.0"):
        anat.sweep(levels=[-1.0])
    with pytest.raises(ValueError, match="gain factor 0.0"):
        anat.sweep(gains=[0.0])
    with pytest.raises(ValueError, match="unknown controller|unknown"):
        anat.sweep(controllers=["nope"])
    with pytest.raises(ValueError, match="`seeds` is empty"):
        anat.sweep(seeds=[])


def test_progress_on_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    anat.sweep(controllers=["pd_gravity"], levels=[0.0, 0.1], duration=0.05)
    err = capsys.readouterr().err
    assert "2/2 runs" in err and err.endswith("\n")


def test_dask_cluster_gives_the_same_table() -> None:
    pytest.importorskip("pandas")
    distributed = pytest.importorskip("distributed")
    local = anat.sweep(**SMALL)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = anat.sweep(client=client, **SMALL)
        pids = set(client.run(lambda: __import__("os").getpid()).values())
    assert len(pids) == 2
    assert remote.equals(local), (remote, local)
    # A model given by the caller travels to the workers pickled.
    m = anat.Model.anat(q6=0.1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        remote = anat.sweep(m, client=client, **SMALL)
    assert remote.equals(anat.sweep(m, **SMALL))
