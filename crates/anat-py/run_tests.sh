#!/usr/bin/env bash
# Build and install the `anat` Python package into the project venv, then run
# its pytest suite. Idempotent; works on a fresh machine after
# `python3 -m venv .venv` (or creates the venv itself). Run from anywhere.
#
#   VENV=/path/to/venv   the virtual environment (default: <repo>/.venv)
#   CARGO_TARGET_DIR     cargo's build directory (default: <repo>/target)
#   extra arguments go to pytest, e.g. `run_tests.sh -k mujoco -x`
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
VENV=${VENV:-$ROOT/.venv}

if [ ! -x "$VENV/bin/python" ]; then
  "${PYTHON:-python3}" -m venv "$VENV"
fi
PY=$VENV/bin/python
# maturin must be on PATH for pip's build step.
export PATH="$VENV/bin:$PATH"

# Build backend and test requirements (pip leaves satisfied ones alone).
"$PY" -m pip install -q "maturin>=1.9.4,<2" numpy pytest mypy typing_extensions \
  matplotlib mujoco pin example-robot-data "dask[distributed]" pandas

# Build the abi3 wheel with the venv's maturin and install it (always
# reinstalled: cargo only recompiles what changed).
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}
export CARGO_BUILD_JOBS=${CARGO_BUILD_JOBS:-2}
"$PY" -m pip install -q --no-build-isolation --no-deps --force-reinstall "$HERE"

# The tests import the installed package, never python/anat/ from the tree.
cd "$HERE"
MPLBACKEND=Agg exec "$PY" -m pytest -q -p no:cacheprovider tests "$@"
