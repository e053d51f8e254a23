#!/usr/bin/env bash
# The accuracy figures of docs/accuracy.md in one command, each scored against the
# truth of the generator that made the survey:
#
#   benches/accuracy.sh            # about 20 min on 2 cores
#   BIN=/tmp/ascdams-old benches/accuracy.sh   # another build's figures
#
# - `ascdams synth` pairs at seeds 1, 3 and 7 (the default walk drift: heading drift
#   in time with varying speed and pauses, a wandering scale) and a repeat survey
#   of an unchanged gully (`--no-change`), each through `ascdams run`, scored by
#   benches/score_synth.py;
# - when ../shared/gullygen is beside the checkout: its `paper` (seeds 1, 2, 3),
#   `steep` (7, 8, 9) and `nobaro` (1) cases through `ascdams run`, scored by its own
#   score.py (`change` and `dbadc`), and `paper`/`steep` again with one control
#   point halfway and with two a third and two thirds along each walk
#   (benches/gullygen_control.py), through `process` and `score.py dbadc`;
# - the synth pairs' correction again without their end point (`process`);
# - for each, benches/score_flags.py: the end's miss against the uncertainty the
#   correction states there, and which bodies the report flags `baseline_poor`;
#   and benches/registration_truth.py: the registration against every map point's
#   true position (synth `--true-points`, gullygen `--dump-true-points`).
# Every finding is printed; the log of each case is in $WORK/<case>.score.
# Python with numpy, scipy and laspy (PY, default target/python's, as scripts/setup test
# installs it) runs gullygen and benches/registration_truth.py.
# The tables of docs/accuracy.md: python3 benches/accuracy_table.py $WORK.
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
  "$BIN" synth --quiet --out "$s" --true-points "$@" > /dev/null
  if ! "$BIN" --quiet run "$s/catalogue.toml" --out "$s.out" > "$s.log" 2>&1; then
    echo "== $name: run failed"; tail -3 "$s.log"; return
  fi
  echo "== synth $name ($*)"
  { python3 benches/score_synth.py "$s" "$s.out"; python3 benches/score_flags.py "$s" "$s.out"
    "$PY" benches/registration_truth.py "$s" "$s.out" | tail -1; } | tee "$s.score"
}

score_synth seed1 --seed 1
score_synth seed3 --seed 3
score_synth seed7 --seed 7
score_synth repeat1 --seed 1 --no-change

# the correction alone where the catalogue gives no end point (the synth pairs'
# catalogues give one)
for seed in 1 3 7; do
  s="$WORK/noend$seed"
  rm -rf "$s.out"
  sed '/^end *=/d' "$WORK/seed$seed/catalogue.toml" > "$WORK/seed$seed/noend.toml"
  "$BIN" --quiet process "$WORK/seed$seed/noend.toml" --out "$s.out" > "$s.log" 2>&1 || { echo "noend $seed: process failed"; continue; }
  echo "== synth seed $seed, no end point"
  { python3 benches/score_synth.py "$WORK/seed$seed" "$s.out"; python3 benches/score_flags.py "$WORK/seed$seed" "$s.out"; } | tee "$s.score"
done

if [ -f "$GG/gullygen.py" ]; then
  for c in paper:1 paper:2 paper:3 steep:7 steep:8 steep:9 nobaro:1; do
    kind=${c%:*} seed=${c#*:} d="$WORK/$kind$seed"
    [ -f "$d/truth/2023-11_points_true.npz" ] || "$PY" "$GG/gullygen.py" --out "$d" --case "$kind" --seed "$seed" --dump-true-points > "$d.gen.log" 2>&1
    rm -rf "$d.out"
    if ! "$BIN" --quiet run "$d/catalogue.toml" --out "$d.out" > "$d.log" 2>&1; then
      echo "== gullygen $kind $seed: run failed"; tail -3 "$d.log"; continue
    fi
    echo "== gullygen $kind seed $seed"
    { "$PY" "$GG/score.py" dbadc "$d" "$d.out" 2023-02,2023-11 | grep end-point
      "$PY" "$GG/score.py" change "$d" "$d.out"
      python3 benches/score_flags.py "$d" "$d.out"
      "$PY" benches/registration_truth.py "$d" "$d.out" | tail -1; } | tee "$d.score"
    if [ "$kind" != nobaro ]; then
      for v in cp1:0.5 cp:0.333,0.667; do
        tag=${v%:*} at=${v#*:}
        "$PY" benches/gullygen_control.py "$d" "$d.$tag" "$at"
        rm -rf "$d.$tag.out"
        "$BIN" --quiet process "$d.$tag/catalogue.toml" --out "$d.$tag.out" > "$d.$tag.log" 2>&1 || { echo "control points: process failed"; continue; }
        echo "-- with control points at $at of the walk"
        { "$PY" "$GG/score.py" dbadc "$d.$tag" "$d.$tag.out" 2023-02,2023-11 | grep end-point
          python3 benches/score_flags.py "$d.$tag" "$d.$tag.out"; } | tee "$d.$tag.score"
      done
    fi
  done
else
  echo "(no $GG beside the checkout: gullygen cases skipped)"
fi
