"""py4dgeo's M3C2 on the same core points, normals and aligned epochs as `ascdams compare`.

    python3 benches/m3c2_py4dgeo.py OUT/epochs/<from>/map_corrected.laz OUT/comparisons/<from>__<to>

Reads the reference map, the comparison's `map_to_aligned.laz` and `m3c2.laz`
(core points with ascdams's normals and distances), runs py4dgeo 1.2 with the same
normals, cylinder radius and length, times it, and prints the agreement.
"""
import json
import sys
import time

import laspy
import numpy as np
import py4dgeo


def xyz(path):
    las = laspy.read(path)
    return np.column_stack([las.x, las.y, las.z]).astype(np.float64), las


def main():
    ref_path, cmp_dir = sys.argv[1], sys.argv[2]
    radius = float(sys.argv[3]) if len(sys.argv) > 3 else 0.5
    max_dist = float(sys.argv[4]) if len(sys.argv) > 4 else 3.0
    a, _ = xyz(ref_path)
    b, _ = xyz(f"{cmp_dir}/map_to_aligned.laz")
    cores, las = xyz(f"{cmp_dir}/m3c2.laz")
    normals = np.column_stack([las["normal_x"], las["normal_y"], las["normal_z"]]).astype(np.float64)
    ours = np.asarray(las["m3c2_distance_m"], dtype=np.float64)
    t0 = time.perf_counter()
    e1, e2 = py4dgeo.Epoch(a), py4dgeo.Epoch(b)
    m = py4dgeo.M3C2(
        epochs=(e1, e2),
        corepoints=cores,
        corepoint_normals=normals,
        cyl_radius=radius,
        max_distance=max_dist,
    )
    distances, _unc = m.run()
    t = time.perf_counter() - t0
    ok = np.isfinite(distances) & np.isfinite(ours)
    diff = distances[ok] - ours[ok]
    print(json.dumps({
        "core_points": int(len(cores)),
        "both_measured": int(ok.sum()),
        "py4dgeo_seconds": round(t, 2),
        "median_abs_difference_m": float(np.median(np.abs(diff))),
        "p95_abs_difference_m": float(np.percentile(np.abs(diff), 95)),
        "within_1cm": float(np.mean(np.abs(diff) < 0.01)),
    }, indent=1))


if __name__ == "__main__":
    main()
