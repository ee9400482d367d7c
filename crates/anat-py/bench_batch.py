#!/usr/bin/env python3
"""Batched RNEA on the Panda from Python (a benchmark, not a test).

    python crates/anat-py/bench_batch.py [--k 100000] [--repeat 5]

K states (the first 100 states of the Pinocchio fixture
tests/data/reference/panda.json, the ones criterion's `rnea/panda` cycles
through, tiled to K rows) are evaluated by one `Model.rnea(Q, V, A, threads=t)`
call for t = 1 and 2, by a Python loop of single `Model.rnea` calls, and by a
Python loop of `pinocchio.rnea` (if pinocchio is installed). Prints the best of
`--repeat` wall times per state, the cores busy (CPU time / wall time) and the
machine's load, since the machine may be shared. Compare the one-thread number
with `cargo bench --bench dynamics -- '^rnea/panda$'` (the kernel alone).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

import anat

ROOT = Path(__file__).resolve().parent.parent.parent


def best(f: Callable[[], Any], repeat: int) -> tuple[float, float]:
    """Best wall time of `repeat` calls, and the cores busy in that call."""
    out = []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        f()
        wall = time.perf_counter() - t0
        out.append((wall, (time.process_time() - c0) / wall))
    return min(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--k", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--loop-k", type=int, default=20_000, help="states of the Python loops")
    a = ap.parse_args()
    fx = json.loads((ROOT / "tests/data/reference/panda.json").read_text())
    urdf = ROOT / fx["urdf"]
    m = anat.Model.from_urdf(urdf, tip=fx["tip"], lock=fx["locked"], gravity=fx["gravity"])
    s = fx["samples"][:100]
    reps = -(-a.k // len(s))
    Q, V, A = (np.tile(np.array([x[k] for x in s]), (reps, 1))[: a.k].copy() for k in ("q", "v", "a"))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"cores: {os.cpu_count()}, load average (1 min): {load:.2f}, anat {anat.__version__}, "
          f"Panda (7 DOF), K = {a.k}")
    ref = np.stack([m.rnea(Q[i], V[i], A[i]) for i in range(len(s))])
    results = {}
    for t in (1, 2):
        out = m.rnea(Q, V, A, threads=t)
        assert np.array_equal(out[: len(s)], ref)  # the batch is the single calls
        wall, cores = best(lambda: m.rnea(Q, V, A, threads=t), a.repeat)
        results[t] = wall
        print(f"anat batched, threads={t}:  {wall / a.k * 1e9:8.1f} ns/state   (cores busy {cores:.2f}, "
              f"CPU {wall * cores / a.k * 1e9:.1f} ns/state)")
    print(f"  speed-up of 2 threads over 1: {results[1] / results[2]:.2f}")
    # What the machine gives two threads right now: a workload known to run
    # in parallel (hashlib releases the GIL), one vs two threads.
    blob = bytes(32 << 20)

    def h2() -> None:
        ts = [threading.Thread(target=lambda: hashlib.sha256(blob).digest()) for _ in range(2)]
        for th in ts:
            th.start()
        for th in ts:
            th.join()

    h1w, _ = best(lambda: [hashlib.sha256(blob).digest() for _ in range(2)], a.repeat)
    h2w, _ = best(h2, a.repeat)
    print(f"  reference (2 x sha256 of 32 MiB, GIL released): speed-up of 2 threads {h1w / h2w:.2f}")
    n = min(a.loop_k, a.k)
    wall, _ = best(lambda: [m.rnea(Q[i], V[i], A[i]) for i in range(n)], max(1, a.repeat // 2))
    print(f"anat loop of single calls:  {wall / n * 1e9:8.1f} ns/state")
    try:
        import pinocchio as pin
    except ImportError:
        print("pinocchio: not installed")
        return
    full = pin.buildModelFromUrdf(str(urdf))
    ids = [full.getJointId(j) for j in fx["locked"]]
    pm = pin.buildReducedModel(full, ids, pin.neutral(full))
    pm.gravity = pin.Motion(np.array(fx["gravity"], dtype=float), np.zeros(3))
    pd = pm.createData()
    assert np.allclose(pin.rnea(pm, pd, Q[0], V[0], A[0]), ref[0], rtol=1e-9, atol=1e-9)
    wall, _ = best(lambda: [pin.rnea(pm, pd, Q[i], V[i], A[i]) for i in range(n)], max(1, a.repeat // 2))
    print(f"pinocchio loop (pin.rnea):  {wall / n * 1e9:8.1f} ns/state   (pinocchio {pin.__version__})")


if __name__ == "__main__":
    main()
