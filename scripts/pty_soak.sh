#!/usr/bin/env bash
# Soak test of the host loop over a pty: N consecutive 10 s runs of
# `anat run` (default options) against a fresh `anat mcu-sim --nodes 3` each,
# optionally while two busy loops keep both cores loaded. Prints each run's
# outcome, each failure's reason and the count; exits 0 when every run completed.
#
#   scripts/pty_soak.sh N [--load] [--no-rt] [--duration S] [-- EXTRA anat run OPTIONS]
#
# Both processes ask for SCHED_FIFO (their default); --no-rt passes --no-rt to both.
#
# Uses target/release/anat (cargo build --release first) or $ANAT.
set -uo pipefail
cd "$(dirname "$0")/.."
N=${1:?usage: scripts/pty_soak.sh N [--load] [--no-rt] [--duration S] [-- anat run options]}
shift
LOAD=0
DUR=10
EXTRA=()
EMU_ARGS=()
while [ $# -gt 0 ]; do
  case "$1" in
    --load) LOAD=1 ;;
    --no-rt) EMU_ARGS=(--no-rt); EXTRA=(--no-rt "${EXTRA[@]}") ;;
    --duration) DUR=$2; shift ;;
    --) shift; EXTRA+=("$@"); break ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
BIN=${ANAT:-target/release/anat}
[ -x "$BIN" ] || { echo "no $BIN: cargo build --release --bin anat" >&2; exit 2; }
WORK=$(mktemp -d)
LOADERS=()
EMU=
cleanup() {
  [ -n "$EMU" ] && kill "$EMU" 2>/dev/null
  for p in "${LOADERS[@]}"; do kill "$p" 2>/dev/null; done
  rm -rf "$WORK"
}
trap cleanup EXIT
if [ "$LOAD" = 1 ]; then
  for _ in 1 2; do
    yes > /dev/null &
    LOADERS+=($!)
  done
fi
echo "soak: $N runs of ${DUR} s, load: $([ "$LOAD" = 1 ] && echo 'two busy loops' || echo none), $(uptime | sed 's/.*load/load/')"
ok=0
for i in $(seq 1 "$N"); do
  "$BIN" mcu-sim --nodes 3 "${EMU_ARGS[@]}" > "$WORK/emu.out" 2> "$WORK/emu.err" &
  EMU=$!
  path=
  for _ in $(seq 1 100); do
    path=$(sed -n 's/^pty: //p' "$WORK/emu.out" 2>/dev/null | head -1)
    [ -n "$path" ] && break
    sleep 0.05
  done
  if [ -z "$path" ]; then
    echo "run $i: emulator did not start: $(cat "$WORK/emu.err")"
    kill "$EMU" 2>/dev/null; wait "$EMU" 2>/dev/null; EMU=
    continue
  fi
  "$BIN" run --port "$path" --duration "$DUR" --telemetry "$WORK/t.csv" "${EXTRA[@]}" \
    > /dev/null 2> "$WORK/run.err"
  rc=$?
  kill "$EMU" 2>/dev/null; wait "$EMU" 2>/dev/null; EMU=
  stats=$(grep -E '^(cycles|state age|timeouts)' "$WORK/run.err" | tr '\n' ' ')
  # One line per run: state age p99 and max (us), deadline misses, bridged node-cycles.
  echo "$stats" | sed -nE 's/.*deadline misses ([0-9]+).*state age p50 [0-9]+ us  p99 ([0-9]+) us  max ([0-9]+) us.* lost ([0-9]+) .*/\2 \3 \1 \4/p' >> "$WORK/ranges"
  if [ "$rc" = 0 ]; then
    ok=$((ok + 1))
    echo "run $i: completed; $stats"
  else
    echo "run $i: exit $rc: $(grep -vE '^(anat run:|cycles|wake-up|state age|timeouts|tracking|node |telemetry|safe stop)' "$WORK/run.err" | tr '\n' ' ') $stats"
    grep -E '^event:' "$WORK/emu.out" | grep -v -E 'enabled|disabled|configured' | sed 's/^/    emulator /'
  fi
done
if [ -s "$WORK/ranges" ]; then
  awk 'NR == 1 { for (i = 1; i <= 4; i++) lo[i] = hi[i] = $i }
       { for (i = 1; i <= 4; i++) { if ($i < lo[i]) lo[i] = $i; if ($i > hi[i]) hi[i] = $i } }
       END { printf "soak: per run (%d runs with a report): state age p99 %.1f-%.1f ms, max %.1f-%.1f ms; deadline misses %d-%d; bridged node-cycles %d-%d\n",
             NR, lo[1] / 1e3, hi[1] / 1e3, lo[2] / 1e3, hi[2] / 1e3, lo[3], hi[3], lo[4], hi[4] }' "$WORK/ranges"
fi
echo "soak: $ok/$N runs completed ($(uptime | sed 's/.*load/load/'))"
[ "$ok" = "$N" ]
