#!/usr/bin/env bash
# `ascdams m3c2` against py4dgeo 1.2 on the same two clouds, core points and
# parameters, end to end (reading the LAZ files, M3C2, writing the distances):
#
#   benches/m3c2_cli.sh                      # 5 M + 5 M points, 500 k core points
#   POINTS=1000000 CORES=100000 benches/m3c2_cli.sh
#   TILED=2000000 benches/m3c2_cli.sh        # also tile by tile, about 2 M points a tile
#
# The clouds: a rough valley floor and walls (sampled at random, 1 cm noise), the
# second with a 0.5 m lobe of deposition and a 0.8 m cut; UTM coordinates. py4dgeo
# gets them shifted to a local origin (it searches in single precision). Prints
# each tool's time and peak memory (/usr/bin/time) and their agreement.
set -euo pipefail
cd "$(dirname "$0")/.."
POINTS=${POINTS:-5000000}
CORES=${CORES:-500000}
WORK=${WORK:-/tmp/ascdams-m3c2-bench}
mkdir -p "$WORK"
python3 -c "import laspy, lazrs, py4dgeo" 2>/dev/null || python3 -m pip install --quiet laspy lazrs py4dgeo==1.2.0
cargo build --release --quiet --bin ascdams
python3 - "$WORK" "$POINTS" "$CORES" <<'PY'
import sys, numpy as np, laspy
work, n, k = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
def surface(seed, later):
    r = np.random.default_rng(seed)
    x = r.uniform(0, 600, n); y = r.uniform(-30, 30, n)
    z = 0.08 * x + 0.02 * y * y + 0.3 * np.sin(x / 7) * np.cos(y / 5) + r.normal(0, 0.01, n)
    if later:
        z += 0.5 * np.exp(-((x - 200) ** 2 + y ** 2) / 200.0)
        z -= 0.8 * ((x > 400) & (x < 450) & (np.abs(y) < 4))
    h = laspy.LasHeader(version="1.4", point_format=6)
    h.scales = [0.001] * 3; h.offsets = [452000.0, 3430000.0, 1500.0]
    las = laspy.LasData(h); las.x = x + 452000.0; las.y = y + 3430000.0; las.z = z + 1600.0
    las.write(f"{work}/{'b' if later else 'a'}.laz")
    return np.column_stack([las.x, las.y, las.z])
a = surface(1, False); surface(2, True)
c = a[np.random.default_rng(3).choice(len(a), k, replace=False)]
np.savetxt(f"{work}/cores.csv", c, delimiter=",", header="x,y,z", comments="", fmt="%.3f")
PY
timed() { /usr/bin/time -f "TIME %e %M" "$@" > "$WORK/last.log" 2>&1; awk '/^TIME/ {printf "%s s, %.0f MB peak", $2, $3 / 1024}' "$WORK/last.log"; }
ours=$(timed target/release/ascdams m3c2 --quiet "$WORK/a.laz" "$WORK/b.laz" --cores "$WORK/cores.csv" \
  --normal-radius 1.0 --cyl-radius 0.5 --cyl-halflen 2.5 --out "$WORK/ours.csv")
theirs=$(timed python3 - "$WORK" <<'PY'
import sys, numpy as np, py4dgeo
w = sys.argv[1]
e1, e2 = py4dgeo.read_from_las(f"{w}/a.laz", f"{w}/b.laz")
c = np.loadtxt(f"{w}/cores.csv", delimiter=",", skiprows=1)
o = c[0].copy()
e1, e2 = py4dgeo.Epoch(e1.cloud - o), py4dgeo.Epoch(e2.cloud - o)
m = py4dgeo.M3C2(epochs=(e1, e2), corepoints=c - o, cyl_radius=0.5, normal_radii=(1.0,), max_distance=2.5, registration_error=0.0)
d, u = m.run()
np.savetxt(f"{w}/py4dgeo.csv", np.column_stack([d, u["lodetection"]]), delimiter=",", header="distance,lod", comments="")
PY
)
agree=$(python3 - "$WORK" <<'PY'
import sys, numpy as np
w = sys.argv[1]
a = np.genfromtxt(f"{w}/ours.csv", delimiter=",", names=True)["distance"]
b = np.genfromtxt(f"{w}/py4dgeo.csv", delimiter=",", names=True)["distance"]
both = np.isfinite(a) & np.isfinite(b); one = np.isfinite(a) ^ np.isfinite(b); d = np.abs(a[both] - b[both])
print(f"median |difference| {np.median(d):.2e} m, 95th percentile {np.percentile(d, 95):.2e} m, defined by one tool only {100 * one.mean():.3f} %")
PY
)
echo "| $POINTS + $POINTS points, $CORES core points | ascdams m3c2: $ours | py4dgeo 1.2: $theirs | $agree |"
if [ -n "${TILED:-}" ]; then
  tiled=$(timed target/release/ascdams m3c2 "$WORK/a.laz" "$WORK/b.laz" --cores "$WORK/cores.csv" \
    --normal-radius 1.0 --cyl-radius 0.5 --cyl-halflen 2.5 --out "$WORK/tiled.csv" --max-points "$TILED")
  tiles=$(grep -c "M3C2 tile" "$WORK/last.log" || true)
  same=$(python3 - "$WORK" <<'PY'
import sys, numpy as np
w = sys.argv[1]
a = np.genfromtxt(f"{w}/ours.csv", delimiter=",", names=True)["distance"]
b = np.genfromtxt(f"{w}/tiled.csv", delimiter=",", names=True)["distance"]
both = np.isfinite(a) & np.isfinite(b)
print(f"largest |difference| from the whole run {np.abs(a[both] - b[both]).max():.1e} m, defined in one run only {(np.isfinite(a) ^ np.isfinite(b)).sum()}")
PY
)
  echo "| tile by tile, --max-points $TILED ($tiles tiles) | ascdams m3c2: $tiled | | $same |"
fi
