#!/usr/bin/env bash
# The accuracy figures of docs/accuracy.md in one command, each scored against the
# truth of the generator that made the survey:
#
#   benches/accuracy.sh            # about 25 min on 2 cores
#   BIN=/tmp/ascdams-old benches/accuracy.sh   # another build's figures
#
# - `ascdams synth` pairs at seeds 1, 3 and 7 (the default walk drift: heading drift
#   in time with varying speed and pauses, a wandering scale) and a repeat survey
#   of an unchanged gully (`--no-change`), each through `ascdams run`, scored by
#   benches/score_synth.py;
# - when ../shared/gullygen is beside the checkout: its `paper` (seeds 1, 2, 3),
#   `steep` (7, 8, 9) and `nobaro` (1) cases through `ascdams run`, scored by its own
#   score.py (`change` and `dbadc`), and `paper`/`steep` again with two control
#   points a third and two thirds along each walk (benches/gullygen_control.py),
#   through `process` and `score.py dbadc`;
# - for each, benches/score_flags.py: the end's miss against the uncertainty the
#   correction states there, and which bodies the report flags `baseline_poor`.
# Every finding is printed; the log of each case is in $WORK/<case>.score.
# Python with numpy and laspy is needed for gullygen (PY, default target/python's).
set -uo pipefail
cd "$(dirname "$0")/.."
WORK=${WORK:-/tmp/ascdams-accuracy}
PY=${PY:-target/python/bin/python3}
GG=${GG:-../shared/gullygen}
mkdir -p "$WORK"
# BIN=path/to/ascdams scores that binary instead of building this checkout's
if [ -z "${BIN:-}" ]; then
  cargo build --release --quiet --bin ascdams
  BIN=$PWD/target/release/ascdams
fi

score_synth() { # name, synth flags...
  local name=$1; shift
  local s="$WORK/$name"
  rm -rf "$s" "$s.out"
  "$BIN" synth --quiet --out "$s" "$@" > /dev/null
  if ! "$BIN" --quiet run "$s/catalogue.toml" --out "$s.out" > "$s.log" 2>&1; then
    echo "== $name: run failed"; tail -3 "$s.log"; return
  fi
  echo "== synth $name ($*)"
  { python3 benches/score_synth.py "$s" "$s.out"; python3 benches/score_flags.py "$s" "$s.out"; } | tee "$s.score"
}

score_synth seed1 --seed 1
score_synth seed3 --seed 3
score_synth seed7 --seed 7
score_synth repeat1 --seed 1 --no-change

if [ -f "$GG/gullygen.py" ]; then
  for c in paper:1 paper:2 paper:3 steep:7 steep:8 steep:9 nobaro:1; do
    kind=${c%:*} seed=${c#*:} d="$WORK/$kind$seed"
    [ -f "$d/truth.json" ] || "$PY" "$GG/gullygen.py" --out "$d" --case "$kind" --seed "$seed" > "$d.gen.log" 2>&1
    rm -rf "$d.out"
    if ! "$BIN" --quiet run "$d/catalogue.toml" --out "$d.out" > "$d.log" 2>&1; then
      echo "== gullygen $kind $seed: run failed"; tail -3 "$d.log"; continue
    fi
    echo "== gullygen $kind seed $seed"
    { "$PY" "$GG/score.py" dbadc "$d" "$d.out" 2023-02,2023-11 | grep end-point
      "$PY" "$GG/score.py" change "$d" "$d.out"
      python3 benches/score_flags.py "$d" "$d.out"; } | tee "$d.score"
    if [ "$kind" != nobaro ]; then
      "$PY" benches/gullygen_control.py "$d" "$d.cp" 0.333,0.667
      rm -rf "$d.cp.out"
      "$BIN" --quiet process "$d.cp/catalogue.toml" --out "$d.cp.out" > "$d.cp.log" 2>&1 || { echo "control points: process failed"; continue; }
      echo "-- with two control points"
      { "$PY" "$GG/score.py" dbadc "$d.cp" "$d.cp.out" 2023-02,2023-11 | grep end-point
        python3 benches/score_flags.py "$d.cp" "$d.cp.out"; } | tee "$d.cp.score"
    fi
  done
else
  echo "(no $GG beside the checkout: gullygen cases skipped)"
fi
