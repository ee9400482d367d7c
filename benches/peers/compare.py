#!/usr/bin/env python3
"""Side-by-side of our Rust dynamics benches and C++ Pinocchio.

    python3 benches/peers/compare.py [--no-cargo] [--no-cpp] [--batches N] [--cpu C] [--repeat K]
                                     [--only ALGO[,ALGO...]] [robot ...]

(a) runs benches/peers/build/pinocchio_bench (building it with build.sh first if it
    is missing or older than its source; the model archives are rewritten from the
    current URDFs every run with <repo>/.venv/bin/python or $PYTHON), pinned with `taskset -c C` (default C = 1);
(b) builds `cargo bench --bench dynamics` unpinned (--no-run), then runs
    `taskset -c C cargo bench --bench dynamics -- --noplot` and reads criterion's
    median point estimate of every benchmark from
    <target>/criterion/**/new/{benchmark,estimates}.json; ids `<algorithm>/<robot>`
    are ours, ids `dynibo/...` naming an algorithm and a robot go into a dynibo column;
(c) prints `algorithm robot anat_ns pinocchio_ns ratio [dynibo_ns]`
    (ratio = anat_ns / pinocchio_ns; < 1 means we are faster).

--only rnea_derivatives,aba_derivatives runs and prints only those algorithms on
both sides (criterion filter `^(A|B)/`, the C++ program's --only): a partial run
while working on one kernel, without the whole suite on a shared machine.

--repeat K runs (a) and (b) alternately K times and keeps each row's smallest
time on each side: on a shared VM a neighbour's burst can slow one whole run by
50 %, and the minimum is the run it did not hit.

If our bench target does not exist (yet) or fails, it says so and prints the
Pinocchio side alone.  --no-cargo skips running cargo but still reads criterion
results already on disk.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
BIN = os.path.join(HERE, "build", "pinocchio_bench")
DATA = os.path.join(HERE, "build", "data")

ALGOS = ["rnea", "crba", "aba", "jacobian", "coriolis", "rnea_derivatives", "aba_derivatives"]
ROBOTS = ["panda", "ur5", "anat", "human"]


def pin_cmd(cpu: str) -> list[str]:
    if shutil.which("taskset"):
        return ["taskset", "-c", cpu]
    print("warning: taskset not found, running unpinned", file=sys.stderr)
    return []


def run_cpp(cpu: str, batches: int, rounds: int, robots: list[str], only: list[str] | None) -> dict:
    src = os.path.join(HERE, "pinocchio_bench.cpp")
    if not os.path.exists(BIN) or os.path.getmtime(src) > os.path.getmtime(BIN):
        print("== building the C++ Pinocchio benchmark (benches/peers/build.sh)", file=sys.stderr)
        subprocess.run(["bash", os.path.join(HERE, "build.sh")], check=True)
    # refresh the model archives / states (cheap), so they follow the current URDFs
    py = os.environ.get("PYTHON") or os.path.join(ROOT, ".venv", "bin", "python")
    subprocess.run(
        [py, os.path.join(ROOT, "scripts", "gen_reference.py"), "--peer-dir", DATA, "--peer-only"]
        + robots, cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
    )
    cmd = pin_cmd(cpu) + [BIN, "--data", DATA, "--batches", str(batches), "--rounds", str(rounds)]
    if only:
        cmd += ["--only", ",".join(only)]
    cmd += robots
    print("== " + " ".join(cmd), file=sys.stderr)
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    sys.stderr.write(out.stderr)
    res = {}
    for line in out.stdout.splitlines():
        parts = line.split()
        if len(parts) == 3:
            res[(parts[0], parts[1])] = float(parts[2])
    return res


def target_dir() -> str:
    env = os.environ.get("CARGO_TARGET_DIR")
    if env:
        return env if os.path.isabs(env) else os.path.join(ROOT, env)
    try:
        meta = subprocess.run(
            ["cargo", "metadata", "--format-version", "1", "--no-deps"],
            cwd=ROOT, check=True, capture_output=True, text=True,
        )
        return json.loads(meta.stdout)["target_directory"]
    except (subprocess.CalledProcessError, FileNotFoundError, KeyError, json.JSONDecodeError):
        return os.path.join(ROOT, "target")


def run_cargo(cpu: str, only: list[str] | None) -> bool:
    """Build then run our criterion bench pinned. False (with a message) if unavailable."""
    if not shutil.which("cargo"):
        print("note: cargo not found; skipping our Rust bench", file=sys.stderr)
        return False
    build = subprocess.run(
        ["cargo", "bench", "--bench", "dynamics", "--no-run"], cwd=ROOT, capture_output=True, text=True
    )
    if build.returncode != 0:
        err = build.stderr.strip().splitlines()
        if any("no bench target named" in l for l in err):
            print("note: our bench `cargo bench --bench dynamics` does not exist yet; "
                  "showing the Pinocchio side only", file=sys.stderr)
        else:
            print("note: `cargo bench --bench dynamics` failed to build; showing the Pinocchio side "
                  "only. Last lines:\n  " + "\n  ".join(err[-15:]), file=sys.stderr)
        return False
    cmd = pin_cmd(cpu) + ["cargo", "bench", "--bench", "dynamics", "--", "--noplot"]
    if only:
        cmd.append("^(" + "|".join(re.escape(a) for a in only) + ")/")
    print("== " + " ".join(cmd), file=sys.stderr)
    r = subprocess.run(cmd, cwd=ROOT)
    if r.returncode != 0:
        print("note: `cargo bench --bench dynamics` failed; showing the Pinocchio side only",
              file=sys.stderr)
        return False
    return True


def split_id(parts: list[str]) -> tuple[str, str] | None:
    """(algorithm, robot) named by id components, e.g. ['rnea','panda'] or ['rnea_panda']."""
    joined = "/".join(parts).lower().replace("-", "_")
    toks = re.split(r"[/_ ]", joined)
    algo = next((t for t in toks if t in ALGOS), None)
    robot = "anat_q6" if "anat_q6" in joined else next((t for t in toks if t in ROBOTS), None)
    return (algo, robot) if algo and robot else None


def read_criterion(tdir: str) -> tuple[dict, dict]:
    ours, dynibo = {}, {}
    croot = os.path.join(tdir, "criterion")
    if not os.path.isdir(croot):
        return ours, dynibo
    for dirpath, _dirs, files in os.walk(croot):
        if os.path.basename(dirpath) != "new" or "estimates.json" not in files:
            continue
        try:
            with open(os.path.join(dirpath, "estimates.json")) as f:
                med = float(json.load(f)["median"]["point_estimate"])
            full_id = None
            if "benchmark.json" in files:
                with open(os.path.join(dirpath, "benchmark.json")) as f:
                    full_id = json.load(f).get("full_id")
        except (OSError, KeyError, ValueError, TypeError):
            continue
        if not full_id:
            full_id = os.path.relpath(os.path.dirname(dirpath), croot).replace(os.sep, "/")
        parts = full_id.split("/")
        if parts[0].lower().startswith("dynibo"):
            head = parts[0][len("dynibo"):].lstrip("_-")
            key = split_id(([head] if head else []) + parts[1:])
            if key:
                dynibo[key] = med
        elif len(parts) == 2 and parts[0] in ALGOS:
            ours[(parts[0], parts[1])] = med
    return ours, dynibo


def fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cpu", default="1", help="CPU to pin to with taskset (default 1)")
    ap.add_argument("--batches", type=int, default=1000, help="C++ timed batches per median")
    ap.add_argument("--rounds", type=int, default=3, help="C++ medians taken (smallest reported)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="alternate both sides K times, keep each row's minimum (default 1)")
    ap.add_argument("--no-cargo", action="store_true", help="do not run cargo bench; read existing results")
    ap.add_argument("--no-cpp", action="store_true", help="do not run the C++ Pinocchio bench")
    ap.add_argument("--only", default=None,
                    help="comma-separated algorithms to run and print (default: all of " + ",".join(ALGOS) + ")")
    ap.add_argument("robots", nargs="*", default=ROBOTS)
    args = ap.parse_args()
    only = [a for a in args.only.split(",") if a] if args.only else None
    if only:
        bad = [a for a in only if a not in ALGOS]
        if bad:
            ap.error(f"--only: unknown algorithm(s) {', '.join(bad)}; known: {', '.join(ALGOS)}")

    def keep_min(acc: dict, new: dict) -> None:
        for k, v in new.items():
            acc[k] = min(v, acc.get(k, v))

    pin_ns, ours, dynibo = {}, {}, {}
    for rep in range(max(1, args.repeat)):
        if args.repeat > 1:
            print(f"== repeat {rep + 1} of {args.repeat}", file=sys.stderr)
        if not args.no_cpp:
            keep_min(pin_ns, run_cpp(args.cpu, args.batches, args.rounds, args.robots, only))
        ran = False if args.no_cargo else run_cargo(args.cpu, only)
        if ran or args.no_cargo:
            o, d = read_criterion(target_dir())
            if only:
                # The filter runs no dynibo group: what is on disk is from an earlier run.
                d = {}
            keep_min(ours, o)
            keep_min(dynibo, d)
            if not o and not d:
                print(f"note: no criterion results for {'/'.join(only or ALGOS)} found under "
                      f"{os.path.join(target_dir(), 'criterion')}", file=sys.stderr)
        if args.no_cargo and args.no_cpp:
            break

    robots = list(args.robots)
    for (_, r) in list(ours) + list(dynibo):
        if r not in robots:
            robots.append(r)
    cols = ["algorithm", "robot", "anat_ns", "pinocchio_ns", "ratio"] + (["dynibo_ns"] if dynibo else [])
    rows = []
    for algo in only or ALGOS:
        for r in robots:
            a, p, d = ours.get((algo, r)), pin_ns.get((algo, r)), dynibo.get((algo, r))
            if a is None and p is None and d is None:
                continue
            ratio = f"{a / p:.2f}" if a is not None and p else "-"
            row = [algo, r, fmt(a), fmt(p), ratio] + ([fmt(d)] if dynibo else [])
            rows.append(row)
    w = [max(len(c), *(len(row[i]) for row in rows)) if rows else len(c) for i, c in enumerate(cols)]
    print("  ".join(c.ljust(w[i]) for i, c in enumerate(cols)))
    for row in rows:
        print("  ".join(x.ljust(w[i]) if i < 2 else x.rjust(w[i]) for i, x in enumerate(row)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
