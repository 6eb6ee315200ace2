#!/usr/bin/env bash
# The suite on a loaded machine: a fresh clone of this checkout's HEAD with its own venv, two
# CPU-bound processes (one per core of a 2-core machine) started after the install and kept
# running, then `pytest -q test` RUNS times in a row (default 3). A line per run in
# $OUT/summary.txt (default OUT=/tmp/loaded_suite); QUIET=1 runs it once on the quiet machine
# first.   [QUIET=1] bash bench/loaded_suite.sh [RUNS]
set -u
RUNS=${1:-3}
OUT=${OUT:-/tmp/loaded_suite}
SRC=$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)
rm -rf "$OUT" && mkdir -p "$OUT" && git clone -q "$SRC" "$OUT/clone" && cd "$OUT/clone"
make venv > "$OUT/venv.log" 2>&1 || { echo "make venv failed: $OUT/venv.log"; exit 1; }
git log -1 --format=%h > "$OUT/commit"
run() {  # run NAME: the suite once, a line in the summary
  local start rc
  start=$(date +%s)
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python -m pytest -q test -p no:cacheprovider \
    > "$OUT/$1.log" 2>&1
  rc=$?
  echo "$1: exit $rc, $(( $(date +%s) - start )) s: $(tail -1 "$OUT/$1.log")" >> "$OUT/summary.txt"
}
if [ "${QUIET:-0}" = 1 ]; then run quiet; fi
python3 -c "while True: pass" & H1=$!
python3 -c "while True: pass" & H2=$!
trap 'kill $H1 $H2 2>/dev/null' EXIT
for k in $(seq "$RUNS"); do run "loaded$k"; done
