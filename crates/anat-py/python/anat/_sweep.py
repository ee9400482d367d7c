"""``anat.sweep``: the tracking experiment over a grid of controllers x
mismatch levels x seeds x gain factors x trajectories, on local threads or a
Dask cluster, as a table with one row per run (the CLI's ``anat sweep``)."""

from __future__ import annotations

import importlib
import math
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from typing import Any, Iterable, Optional, Sequence, Union

import numpy as np

from . import _anat

#: Mismatch levels of ``anat sweep`` without ``--levels`` [fraction].
DEFAULT_LEVELS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5)

#: Options the grid sets itself (not accepted in ``**options``).
GRID_KEYS = frozenset({"mismatch", "seed", "controller", "trajectory"})

#: Scalar metrics of a row [m, m, m, control periods].
SCALAR_METRICS = ("ws_rms", "ws_max", "ik_max_error", "steps")
#: Per-joint metrics: columns ``<name>_<joint>``, joints counted from 1.
JOINT_METRICS = ("joint_rms", "joint_max", "peak_tau", "tau_tv")


def columns(dof: int) -> list[str]:
    """The table's columns for a ``dof``-joint model, in order."""
    cols = ["controller", "mismatch", "seed", "gain", "trajectory", "error"]
    cols += list(SCALAR_METRICS)
    cols += [f"{m}_{j}" for m in JOINT_METRICS for j in range(1, dof + 1)]
    return cols


def _traj_label(t: Any, i: int) -> str:
    return t if isinstance(t, str) else f"waypoints[{i}]"


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """One run of the grid (what every worker executes): a row of the table.
    A failure is caught and reported in the row's ``error`` (metrics NaN)."""
    from . import simulate

    n = job["dof"]
    row: dict[str, Any] = {
        "controller": job["controller"],
        "mismatch": float(job["mismatch"]),
        "seed": int(job["seed"]),
        "gain": float(job["gain"]),
        "trajectory": job["label"],
        "error": "",
    }
    for m in SCALAR_METRICS:
        row[m] = math.nan if m != "steps" else -1
    for m in JOINT_METRICS:
        for j in range(1, n + 1):
            row[f"{m}_{j}"] = math.nan
    try:
        model = job["model"]
        opts = dict(job["options"])
        law = job["controller"]
        kp, kd = job["base_gains"]
        g = job["gain"]
        kp = [g * x for x in kp]
        kd = [g * x for x in kd]
        opts.pop("wn", None)
        if law == "computed_torque":
            # Its gains are (wn^2, 2 wn): scaled, they go in a controller object.
            ctl: Any = _anat.ComputedTorqueController(
                model if model is not None else _anat.Model.anat(), kp, kd)
        else:
            ctl = law
            opts["kp"], opts["kd"] = kp, kd
        res = simulate(
            model, ctl, job["trajectory"], job["preset"],
            mismatch=job["mismatch"], seed=job["seed"], **opts,
        )
        met = res.metrics
        for k in SCALAR_METRICS:
            row[k] = met[k]
        for k in JOINT_METRICS:
            for j in range(n):
                row[f"{k}_{j + 1}"] = float(met[k][j])
    except Exception as e:  # reported in the row, never dropped
        row["error"] = f"{type(e).__name__}: {e}"
    return row


class _Progress:
    """A one-line progress display on stderr (``sweep: 3/12 runs …``)."""

    def __init__(self, total: int, enabled: bool, stream: Any = None) -> None:
        self.total, self.done, self.failed = total, 0, 0
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()

    def step(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.failed += bool(row["error"])
        if not self.enabled:
            return
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done)
        width = 30
        fill = int(width * self.done / max(self.total, 1))
        bar = "#" * fill + "." * (width - fill)
        fail = f", {self.failed} failed" if self.failed else ""
        self.stream.write(
            f"\rsweep [{bar}] {self.done}/{self.total} runs{fail}, "
            f"{el:.1f} s elapsed, ETA {eta:.1f} s"
        )
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def _table(rows: list[dict[str, Any]], cols: list[str], as_pandas: Optional[bool]) -> Any:
    if as_pandas is None or as_pandas:
        try:
            pd: Any = importlib.import_module("pandas")
        except ImportError:
            if as_pandas:
                raise
        else:
            return pd.DataFrame(rows, columns=cols)
    records: Any = np.rec.fromrecords
    return records([tuple(r[c] for c in cols) for r in rows], names=cols)


def sweep(
    model: Optional[_anat.Model] = None,
    controllers: Union[str, Sequence[str]] = "all",
    levels: Iterable[float] = DEFAULT_LEVELS,
    seeds: Iterable[int] = (1,),
    gains: Iterable[float] = (1.0,),
    trajectories: Iterable[Any] = ("rectangle",),
    preset: str = "realistic",
    *,
    client: Any = None,
    threads: Optional[int] = None,
    progress: bool = True,
    as_pandas: Optional[bool] = None,
    **options: Any,
) -> Any:
    """Run ``simulate`` for every combination of ``controllers`` (names, or
    ``"all"``: every law) x ``levels`` (model mismatch [fraction], as
    ``anat sweep --levels``) x ``seeds`` (noise seeds) x ``gains`` (factors
    on each law's Kp and Kd: the given ``kp``/``kd`` or the model's
    defaults; computed torque's (wn^2, 2 wn)) x ``trajectories`` (names or
    (k, 3) waypoint arrays). ``options`` are ``simulate``'s (``laps``,
    ``duration``, ``kp``, ``kd``, ``wn``, ...), the same for every run.

    Runs on a local thread pool (``threads``, default: all cores; the runs
    release the GIL) or, given a ``dask.distributed.Client`` as ``client``,
    on its cluster; the result is the same either way (every run is
    determined by its parameters and seed). Returns a table (a pandas
    DataFrame when pandas is installed, else a numpy record array; force one
    with ``as_pandas``) with one row per run in grid order: the run's
    parameters, ``error`` (empty, or why the run failed: such a row is kept,
    its metrics NaN and ``steps`` -1), ``ws_rms``, ``ws_max``,
    ``ik_max_error`` [m], ``steps``, and per joint j (from 1) ``joint_rms_j``,
    ``joint_max_j``, ``peak_tau_j``, ``tau_tv_j``. ``progress``: a one-line
    display on stderr."""
    from . import SIMULATE_OPTIONS

    bad = sorted(set(options) & GRID_KEYS)
    if bad:
        raise ValueError(f"{bad} are grid dimensions of sweep (controllers, levels, seeds, trajectories)")
    unknown = sorted(set(options) - SIMULATE_OPTIONS)
    if unknown:
        raise ValueError(f"unknown option(s) {unknown} (known: {sorted(SIMULATE_OPTIONS - GRID_KEYS)})")
    laws = list(_anat.LAWS) if controllers == "all" else (
        [controllers] if isinstance(controllers, str) else list(controllers))
    lv = [float(x) for x in levels]
    sd = [int(x) for x in seeds]
    gs = [float(x) for x in gains]
    tr = list(trajectories)
    for k, v in (("controllers", laws), ("levels", lv), ("seeds", sd), ("gains", gs), ("trajectories", tr)):
        if not v:
            raise ValueError(f"`{k}` is empty")
    for x in lv:
        if not (math.isfinite(x) and x > -1.0):
            raise ValueError(f"mismatch level {x} is out of range: each must be a fraction > -1")
    for x in gs:
        if not (math.isfinite(x) and x > 0.0):
            raise ValueError(f"gain factor {x} is out of range: each must be finite and > 0")
    m = model if model is not None else _anat.Model.anat()
    dof = m.dof
    # Base gains per law, resolved once here (a bad law name fails now).
    base: dict[str, tuple[list[float], list[float]]] = {}
    for law in laws:
        if law != "computed_torque" and "kp" in options and "kd" in options:
            base[law] = (list(map(float, options["kp"])), list(map(float, options["kd"])))
        else:
            base[law] = _anat.law_gains(m, law, options.get("wn"))
    other = {k: v for k, v in options.items() if k not in ("kp", "kd")}
    jobs = [
        {
            "model": model, "dof": dof, "controller": law, "mismatch": lvl, "seed": seed,
            "gain": g, "trajectory": t, "label": _traj_label(t, ti), "preset": preset,
            "base_gains": base[law], "options": other,
        }
        for law in laws
        for lvl in lv
        for seed in sd
        for g in gs
        for ti, t in enumerate(tr)
    ]
    bar = _Progress(len(jobs), progress)
    rows: list[Optional[dict[str, Any]]] = [None] * len(jobs)

    def failed(i: int, e: BaseException) -> dict[str, Any]:
        j = jobs[i]
        row: dict[str, Any] = {c: math.nan for c in columns(dof)}
        row.update(controller=j["controller"], mismatch=j["mismatch"], seed=j["seed"],
                   gain=j["gain"], trajectory=j["label"], steps=-1,
                   error=f"{type(e).__name__}: {e}")
        return row

    if client is None:
        with ThreadPoolExecutor(max_workers=threads or os.cpu_count() or 1) as pool:
            futs = {pool.submit(run_one, j): i for i, j in enumerate(jobs)}
            for f in as_completed(futs):
                i = futs[f]
                try:
                    rows[i] = f.result()
                except Exception as e:  # not raised by run_one; kept for safety
                    rows[i] = failed(i, e)
                bar.step(rows[i])  # type: ignore[arg-type]
    else:
        dask_completed: Any = importlib.import_module("distributed").as_completed

        futures = client.map(run_one, jobs, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for f in dask_completed(futures):
            i = index[f.key]
            try:
                rows[i] = f.result()
            except Exception as e:  # a lost worker, an unpicklable argument
                rows[i] = failed(i, e)
            bar.step(rows[i])  # type: ignore[arg-type]
    return _table([r for r in rows if r is not None], columns(dof), as_pandas)
