#!/usr/bin/env bash
# What `start_accuracy_m` does on gullygen cases (docs/catalogue.md): each case's
# catalogue with its starts as given (A, B) or moved by (+3, −3) m in February and
# (−2, +3) m in November (C, D), taken as exact (A, C) or with start_accuracy_m = 3
# (B, D); `process`, then score.py dbadc's end-point errors and the fitted start
# shift.
#
#   CASES="/tmp/ascdams-accuracy/paper1 /tmp/ascdams-accuracy/steep7" benches/start_accuracy.sh
#
# The cases are gullygen's folders (benches/accuracy.sh writes them under its WORK).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-target/release/ascdams}
PY=${PY:-target/python/bin/python3}
GG=${GG:-../shared/gullygen}
WORK=${WORK:-/tmp/ascdams-start-accuracy}
CASES=${CASES:?give CASES: gullygen case folders}
[ -n "${BIN_GIVEN:-}" ] || cargo build --release --quiet --bin ascdams
mkdir -p "$WORK"
for d in $CASES; do
  case=$(basename "$d")
  for v in A B C D; do
    cat="$WORK/$case.$v.toml"
    python3 - "$d/catalogue.toml" "$cat" "$v" "$d" <<'PY'
import sys, re
src, dst, v, d = sys.argv[1:5]
t = re.sub(r'^(map|trajectory|barometer|dom) = "', lambda m: m.group(1) + ' = "' + d + '/', open(src).read(), flags=re.M)
shifts = {"2023-02": (3, -3), "2023-11": (-2, 3)}
out, cur = [], None
for line in t.split("[[comparison]]")[0].splitlines():
    m = re.match(r'id = "(.*)"', line)
    cur = m.group(1) if m else cur
    m = re.match(r'start = \[(.*)\]', line)
    if m:
        x, y, z = [float(s) for s in m.group(1).split(',')]
        if v in "CD":
            x, y = x + shifts[cur][0], y + shifts[cur][1]
        line = f"start = [{x:.3f}, {y:.3f}, {z:.3f}]" + ("\nstart_accuracy_m = 3.0" if v in "BD" else "")
    out.append(line)
open(dst, "w").write("\n".join(out) + "\n")
PY
    "$BIN" process "$cat" --out "$WORK/$case.$v.out" --quiet --force > "$WORK/$case.$v.log" 2>&1
    # (score.py exits non-zero where a figure misses its aim)
    ends=$({ "$PY" "$GG/score.py" dbadc "$d" "$WORK/$case.$v.out" 2023-02,2023-11 || true; } | grep -o "end-point error [^;]*" | tr '\n' ' ')
    shifts=$(python3 -c "
import json, sys
print(' '.join(str([round(v, 2) for v in json.load(open(f'$WORK/$case.$v.out/epochs/{e}/correction.json'))['start_shift_m']]) for e in ('2023-02', '2023-11')))")
    echo "$case $v: $ends; start shift $shifts"
  done
done
