"""Reference WEVG (paper Eq. 12-13) in Python with scipy's cKDTree, for speed
comparison with ascdams' own. Reads a LAS/LAZ map, smooths it, prints points/s.

python3 benches/wevg_scipy.py FILE [K] [N]    (needs numpy, scipy, laspy, lazrs)
"""
import sys, time
import numpy as np
import laspy
from scipy.spatial import cKDTree

path = sys.argv[1]
k = int(sys.argv[2]) if len(sys.argv) > 2 else 8
n_half = int(sys.argv[3]) if len(sys.argv) > 3 else 8
las = laspy.read(path)
pts = np.column_stack([las.x, las.y, las.z]).astype(np.float64)
t0 = time.perf_counter()
origin = pts.min(axis=0)
p = pts - origin
tree = cKDTree(p)
kk = max(k + 1, 2 * n_half + 1)
dist, idx = tree.query(p, k=kk, workers=2)
rbar = dist[:, 1:k + 1].mean(axis=1)
rho = 3.0 / (4.0 * np.pi * np.maximum(rbar, 1e-6) ** 3)
vox = idx[:, :2 * n_half + 1]
w = rho[vox]
out = (w[:, :, None] * p[vox]).sum(axis=1) / w.sum(axis=1)[:, None] + origin
dt = time.perf_counter() - t0
print(f"scipy cKDTree WEVG (workers=2): {len(pts)} points in {dt:.2f} s: {len(pts) / dt / 1e6:.2f} M points/s")
