#!/usr/bin/env bash
# The benchmarks in one command, side by side with the peer tools on the same data:
#
#   benches/run.sh                 # 1 M, 5 M and 20 M points (about 25 min here)
#   SIZES="1000000 5000000" benches/run.sh
#
# For each size: a synthetic pair (`ascdams synth --points N`; the later epoch has
# 60 % as many points), then, each with its time and peak memory (/usr/bin/time):
#   - LAZ read: ascdams (examples/read_map) against laspy + lazrs;
#   - WEVG: ascdams (examples/wevg_bench) against a scipy cKDTree reference of the
#     same algorithm (benches/wevg_scipy.py, 2 workers) on the corrected map; the
#     reference needs about 1.3 kB a point (6.6 GB at 5 M), so it is left out above
#     SCIPY_MAX points (10 M; 20 M would need 26 GB of this machine's 24);
#   - `process` of the first epoch and `compare` of the pair, as wholes, with their
#     stages;
#   - `run` of the pair end to end into a fresh folder (both epochs, the comparison,
#     the report), and, with OLD_BIN=path/to/an/older/ascdams, the same by that
#     binary in the same run;
#   - M3C2: ascdams's stage inside `compare` against py4dgeo on the same core points,
#     normals and aligned epochs (benches/m3c2_py4dgeo.py).
# Prints a table at the end. Work files go to ${WORK:-/tmp/ascdams-bench}.
# Each stage on its own, with criterion's statistics: `cargo bench --bench stages`
# (benches/stages.rs).
set -euo pipefail
cd "$(dirname "$0")/.."
SIZES=${SIZES:-"1000000 5000000 20000000"}
SCIPY_MAX=${SCIPY_MAX:-10000000}
WORK=${WORK:-/tmp/ascdams-bench}
mkdir -p "$WORK"

python3 -c "import scipy, laspy, lazrs, py4dgeo" 2>/dev/null || python3 -m pip install --quiet scipy laspy lazrs py4dgeo
cargo build --release --quiet --bin ascdams --example read_map --example wevg_bench
BIN=target/release/ascdams
EX=target/release/examples

# runs a command under /usr/bin/time; leaves its stdout+stderr in $WORK/last.log and
# sets SECS and PEAK_MB
timed() {
  /usr/bin/time -f "TIME %e %M" "$@" > "$WORK/last.log" 2>&1
  SECS=$(awk '/^TIME/ {print $2}' "$WORK/last.log")
  PEAK_MB=$(awk '/^TIME/ {printf "%.0f", $3 / 1024}' "$WORK/last.log")
}

rows=()
row() { rows+=("$(printf '| %-9s | %-46s | %9s | %9s | %s |' "$@")"); }

for n in $SIZES; do
  s="$WORK/s$n" o="$WORK/o$n"
  rm -rf "$s" "$o"
  echo "== $n points: synth" >&2
  timed "$BIN" synth --quiet --out "$s" --points "$n"
  row "$n" "synth (both epochs)" "$SECS" "$PEAK_MB" ""
  map="$s/2023-02/GlobalMap.laz"
  pts=$(python3 -c "import laspy,sys; print(laspy.open(sys.argv[1]).header.point_count)" "$map")

  echo "== $n points: LAZ read" >&2
  timed "$EX/read_map" "$map"
  row "$n" "LAZ read, ascdams ($pts points)" "$SECS" "$PEAK_MB" "$(grep -o '[0-9.]* M points/s' "$WORK/last.log")"
  timed python3 benches/laspy_read.py "$map"
  row "$n" "LAZ read, laspy + lazrs" "$SECS" "$PEAK_MB" "$(grep -o '[0-9.]* M points/s' "$WORK/last.log")"
  timed "$EX/read_map" "$map" 3 --xyz
  row "$n" "LAZ read, ascdams, coordinates only" "$SECS" "$PEAK_MB" "$(grep -o '[0-9.]* M points/s' "$WORK/last.log") (as compare reads its epochs)"

  echo "== $n points: process" >&2
  timed "$BIN" process "$s/catalogue.toml" --epoch 2023-02 --out "$o" --force
  stages=$(grep -o 'stages: [^;]*' "$WORK/last.log" | head -1)
  row "$n" "process, epoch 2023-02" "$SECS" "$PEAK_MB" "$stages"
  timed "$BIN" process "$s/catalogue.toml" --epoch 2023-11 --out "$o" --force
  row "$n" "process, epoch 2023-11 (60 %)" "$SECS" "$PEAK_MB" ""

  echo "== $n points: WEVG" >&2
  corrected="$o/epochs/2023-02/map_corrected.laz"
  timed "$EX/wevg_bench" "$corrected"
  row "$n" "WEVG k=8 2N=16, ascdams" "$SECS" "$PEAK_MB" "$(grep -o '[0-9.]* M points/s' "$WORK/last.log")"
  if [ "$n" -le "$SCIPY_MAX" ]; then
    timed python3 benches/wevg_scipy.py "$corrected"
    row "$n" "WEVG, scipy cKDTree reference (2 workers)" "$SECS" "$PEAK_MB" "$(grep -o '[0-9.]* M points/s' "$WORK/last.log")"
  else
    row "$n" "WEVG, scipy cKDTree reference (2 workers)" "—" "—" "not run: over SCIPY_MAX=$SCIPY_MAX (about 1.3 kB a point)"
  fi

  echo "== $n points: compare" >&2
  timed "$BIN" compare "$s/catalogue.toml" --from 2023-02 --to 2023-11 --out "$o" --force
  # compare's own stage lines ("  aligning … on stable ground: 4.7 s"), shortened
  cstages=$(sed -n -e 's/^  reading epochs[^:]*: \([0-9.]*\) s$/reading \1 s/p' \
    -e 's/^  aligning[^:]*: \([0-9.]*\) s$/alignment \1 s/p' \
    -e 's/^  cutting matched[^:]*: \([0-9.]*\) s$/sections \1 s/p' \
    -e 's/^  DEMs of both[^:]*: \([0-9.]*\) s$/DEMs + deposits + DoD \1 s/p' \
    -e 's/^  3-D change[^:]*: \([0-9.]*\) s$/M3C2 \1 s/p' \
    -e "s/^  writing the comparison's products: \([0-9.]*\) s$/writing \1 s/p" "$WORK/last.log" | paste -sd ',' | sed 's/,/, /g')
  row "$n" "compare" "$SECS" "$PEAK_MB" "stages: $cstages"
  echo "== $n points: run" >&2
  rm -rf "$WORK/run$n"
  timed "$BIN" run "$s/catalogue.toml" --out "$WORK/run$n"
  row "$n" "run, end to end (both epochs, compare, report)" "$SECS" "$PEAK_MB" ""
  if [ -n "${OLD_BIN:-}" ]; then
    rm -rf "$WORK/run$n"
    timed "$OLD_BIN" run "$s/catalogue.toml" --out "$WORK/run$n"
    row "$n" "run, end to end, by OLD_BIN" "$SECS" "$PEAK_MB" "$OLD_BIN"
  fi
  timed python3 benches/m3c2_py4dgeo.py "$corrected" "$o/comparisons/2023-02__2023-11"
  p4=$(python3 -c "import json,sys; t=open(sys.argv[1]).read(); d=json.loads(t[t.index('{'):t.rindex('}')+1]); print(f\"{d['py4dgeo_seconds']} s on {d['core_points']} core points; median abs. difference {d['median_abs_difference_m']*1000:.1f} mm\")" "$WORK/last.log")
  row "$n" "M3C2, py4dgeo (same cores, normals, epochs)" "$SECS" "$PEAK_MB" "$p4"
done

echo
echo "| points | what | seconds | peak MB | notes |"
echo "|---|---|---|---|---|"
printf '%s\n' "${rows[@]}"
