#!/usr/bin/env bash
# Build the C++ Pinocchio peer benchmark into benches/peers/build/.
#
#   bash benches/peers/build.sh            # from anywhere
#
# Uses the Python venv at <repo>/.venv (override with PYTHON=/path/to/python),
# installing into it what is missing: pin + example-robot-data + numpy (for the
# model archives) and cmeel-eigen + cmeel-urdfdom-headers (headers; Pinocchio's,
# Boost's and Eigen's all come from the wheels' cmeel.prefix).
#
# Writes:
#   build/data/<robot>.model.txt   reduced Pinocchio models (model.saveToText)
#   build/data/<robot>.states.txt  first 100 fixture states (q v a tau + refs)
#   build/pinocchio_bench          the benchmark binary (-O3 -march=native -DNDEBUG)
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
BUILD="$HERE/build"
PY="${PYTHON:-$ROOT/.venv/bin/python}"
CXX="${CXX:-g++}"

if [ ! -x "$PY" ]; then
  echo "== creating venv $ROOT/.venv"
  python3 -m venv "$ROOT/.venv"
  PY="$ROOT/.venv/bin/python"
fi
if ! "$PY" -c "import pinocchio, numpy" 2>/dev/null \
   || ! "$PY" -m pip show -q cmeel-eigen cmeel-urdfdom-headers >/dev/null 2>&1; then
  echo "== installing pin, example-robot-data, numpy, cmeel-eigen, cmeel-urdfdom-headers"
  "$PY" -m pip install -q pin example-robot-data numpy cmeel-eigen "cmeel-urdfdom-headers==3.0.0"
fi

PREFIX="$("$PY" - <<'EOF'
import os, sysconfig
p = os.path.join(sysconfig.get_paths()["purelib"], "cmeel.prefix")
print(p if os.path.isdir(p) else "")
EOF
)"
if [ -z "$PREFIX" ] || [ ! -f "$PREFIX/include/pinocchio/config.hpp" ]; then
  echo "error: no cmeel.prefix with Pinocchio headers found for $PY" >&2
  exit 1
fi
echo "== cmeel prefix: $PREFIX"
echo "== pinocchio $(grep -m1 'PINOCCHIO_VERSION "' "$PREFIX/include/pinocchio/config.hpp" | cut -d'"' -f2)"

mkdir -p "$BUILD/data"
echo "== writing model archives and states"
(cd "$ROOT" && "$PY" scripts/gen_reference.py --peer-dir "$BUILD/data" --peer-only panda ur5 anat human)

echo "== compiling pinocchio_bench (2-3 minutes; compiler output in build/compile.log)"
# No PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION: every algorithm is instantiated here,
# from the headers, with -march=native; we link only boost_serialization (for the
# text archive), never the wheel's libpinocchio_*.so.
# (-Wno-stringop-overread / -Wno-array-bounds: GCC 12 false positives inside Eigen's
# AVX-512 packet stores.)
if ! "$CXX" -std=c++17 -O3 -march=native -DNDEBUG -Wno-stringop-overread -Wno-array-bounds \
  -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
  -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
  -isystem "$PREFIX/include" -isystem "$PREFIX/include/eigen3" \
  "$HERE/pinocchio_bench.cpp" -o "$BUILD/pinocchio_bench" \
  -L"$PREFIX/lib" -Wl,-rpath,"$PREFIX/lib" -lboost_serialization >"$BUILD/compile.log" 2>&1; then
  tail -40 "$BUILD/compile.log" >&2
  echo "error: compilation failed (full log: $BUILD/compile.log)" >&2
  exit 1
fi
echo "== built $BUILD/pinocchio_bench"
