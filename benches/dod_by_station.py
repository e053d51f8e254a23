"""A comparison's DoD between two stations, by 5-m bins of the reference's chainage:
where a volume goes short. Each DoD cell (dod.tif; its level of detection,
dod_lod.tif) is placed at the station of the nearest vertex of the reference epoch's
trajectory_smoothed.csv, and kept when it lies within WIDTH m of it (default 30).

    python3 benches/dod_by_station.py REF_EPOCH_DIR CMP_DIR S0 S1 [WIDTH]

Prints per bin the cells' median and mean elevation change, and the median on
near-flat cells (the reference DEM's gradient under 0.15); then over S0-S1 the
volume of all cells (m3, no threshold), of the cells beyond their level of
detection, and of the positive cells within it. Needs gdal_translate (gdal-bin)
and numpy, scipy.
"""
import csv, os, sys

import numpy as np
from scipy.spatial import cKDTree

from grids import read_grid  # beside this script, on the path Python gives it

ref, cmp_dir, s0, s1 = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
width = float(sys.argv[5]) if len(sys.argv) > 5 else 30.0


dod, x0, y0, cell = read_grid(os.path.join(cmp_dir, 'dod.tif'))
lod = read_grid(os.path.join(cmp_dir, 'dod_lod.tif'))[0]
dem, rx0, ry0, rcell = read_grid(os.path.join(ref, 'dem.asc'))
assert rcell == cell, 'the reference DEM and the DoD have different cells'
c0, r0 = int(round((x0 - rx0) / cell)), int(round((ry0 - y0) / cell))
dem = dem[r0 : r0 + dod.shape[0], c0 : c0 + dod.shape[1]]
gy, gx = np.gradient(dem, cell)
slope = np.hypot(gx, gy)

with open(os.path.join(ref, 'trajectory_smoothed.csv')) as f:
    path = np.array([[float(r['x']), float(r['y']), float(r['station_m'])] for r in csv.DictReader(f)])
R, C = np.nonzero(np.isfinite(dod))
xy = np.c_[x0 + (C + 0.5) * cell, y0 - (R + 0.5) * cell]
dist, k = cKDTree(path[:, :2]).query(xy)
station = path[k, 2]
dz, lz, sl = dod[R, C], lod[R, C], slope[R, C]
inside = (dist <= width) & (station >= s0) & (station < s1)

print(f'{"from m":>7} {"cells":>6} {"median":>8} {"mean":>8} {"flat median":>11}')
for a in np.arange(s0, s1, 5.0):
    m = inside & (station >= a) & (station < a + 5.0)
    if not m.any():
        continue
    flat = m & (sl < 0.15)
    fm = f'{np.median(dz[flat]):+11.3f}' if flat.any() else f'{"":>11}'
    print(f'{a:7.1f} {int(m.sum()):6d} {np.median(dz[m]):+8.3f} {dz[m].mean():+8.3f} {fm}')
area = cell * cell
beyond = inside & (np.abs(dz) > lz)
print(f'{s0:.1f}-{s1:.1f} m: all cells {dz[inside].sum() * area:+.1f} m3; beyond their level of detection '
      f'{dz[beyond].sum() * area:+.1f} m3 (deposition {dz[beyond & (dz > 0)].sum() * area:.1f}); '
      f'positive cells within it {dz[inside & ~beyond & (dz > 0)].sum() * area:.1f} m3')
