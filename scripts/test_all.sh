#!/usr/bin/env bash
# Every test of the project, Rust, Python and firmware, from a fresh checkout.
# Installs what the tests need (a venv with maturin, pytest, Pinocchio, MuJoCo;
# Debian's AVR toolchain and simavr) when it is missing. Run from anywhere.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
export CARGO_TERM_COLOR=${CARGO_TERM_COLOR:-never}
# Each step's wall time, so that a slow one shows in CI's log.
step_name=
step() {
  [ -n "$step_name" ] && printf '(%s: %d s)\n' "$step_name" $((SECONDS - step_t))
  step_name=$*
  step_t=$SECONDS
  printf '\n==== %s ====\n' "$*"
}
t0=$SECONDS

step "format and lints"
cargo fmt --all --check
cargo clippy --release --workspace --exclude anat-py --all-targets -- -D warnings

step "anat-core builds without std"
cargo build --release -p anat-core --no-default-features

step "Rust tests (release: the numeric tests are heavy)"
cargo test --release --workspace --exclude anat-py

step "documentation builds without warnings"
RUSTDOCFLAGS="-D warnings" cargo doc --release --no-deps -p anat-core -p anat-hw -q

step "Python environment (.venv)"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip

step "Python bindings: build, install, pytest"
bash crates/anat-py/run_tests.sh

step "firmware: host codec test, simulated ATmega16"
make -C firmware check

printf '(%s: %d s)\n' "$step_name" $((SECONDS - step_t))
echo
echo "all tests passed in $((SECONDS - t0)) s"
