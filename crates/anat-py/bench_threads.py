#!/usr/bin/env python3
"""Does anat.simulate release the GIL? Four runs on a 4-thread pool against the
same four runs one after the other (a benchmark, not a test).

    python crates/anat-py/bench_threads.py [--runs 4] [--repeat 3] [--preset realistic]

Prints the best wall time of each way and the speed-up. With the GIL held the
pool could not beat the serial time; released, it approaches min(runs, free
cores). On a shared machine the free cores change from second to second, so the
same is measured for a reference workload known to run in parallel (hashlib
releases the GIL while it hashes): compare the two speed-ups.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import time
from concurrent.futures import ThreadPoolExecutor

import anat


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--preset", default="realistic")
    a = ap.parse_args()
    kw = [dict(preset=a.preset, seed=s) for s in range(a.runs)]
    anat.simulate(**kw[0])  # warm up

    def serial() -> None:
        for k in kw:
            anat.simulate(**k)

    def pooled() -> None:
        with ThreadPoolExecutor(max_workers=a.runs) as pool:
            list(pool.map(lambda k: anat.simulate(**k), kw))

    def best(f) -> tuple[float, float]:
        """Best wall time, and the CPU time / wall time of that repeat (cores used)."""
        out = []
        for _ in range(a.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            wall = time.perf_counter() - t0
            out.append((wall, (time.process_time() - c0) / wall))
        return min(out)

    blob = bytes(256 << 20)

    def h() -> None:
        hashlib.sha256(blob).digest()

    def h_serial() -> None:
        for _ in kw:
            h()

    def h_pooled() -> None:
        with ThreadPoolExecutor(max_workers=a.runs) as pool:
            list(pool.map(lambda _: h(), kw))

    hs, _ = best(h_serial)
    hp, _ = best(h_pooled)
    one, _ = best(lambda: anat.simulate(**kw[0]))
    s, s_cores = best(serial)
    p, p_cores = best(pooled)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"cores: {os.cpu_count()}, load average (1 min): {load:.2f}, anat {anat.__version__}, preset {a.preset}")
    print(f"one simulate:          {one:.3f} s")
    print(f"{a.runs} serial:              {s:.3f} s   (cores busy: {s_cores:.2f})")
    print(f"{a.runs} in a thread pool:    {p:.3f} s   (cores busy: {p_cores:.2f}; {p / one:.2f} x one call, speed-up {s / p:.2f})")
    print(f"reference (sha256 of 256 MiB, GIL released): {a.runs} serial {hs:.3f} s, pool {hp:.3f} s, speed-up {hs / hp:.2f}")


if __name__ == "__main__":
    main()
