#!/usr/bin/env python3
"""The registration of a comparison against every map point's truth.

`benches/registration_truth.py CASE OUT` where CASE holds the true position of
every map point, in map order: written by `ascdams synth --true-points`
(truth/<epoch>_points_true.laz, with `part` and `deposit_m`) or by
`../shared/gullygen/gullygen.py --dump-true-points` (truth/<epoch>_points_true.npz,
with `cls` and `h`); OUT by `ascdams run`.

A point of the later epoch, as `compare` aligned it (map_to_aligned.laz), is
registered right where it lies where the reference's corrected map puts the same
true place: its error is its own (aligned less true) less the reference's error
there (the mean of the reference's corrected-less-true over its points within
0.5 m of the point's true position, by their true positions). On ground that did
not change, that is what the DoD and the deposits see of the registration; it
holds the maps' own deformation too (each epoch's points carry their scanning
keyframe's pose error, which no rigid reach undoes), which a reach's fitted
transform set against the true trajectories would not.

Prints, per 50 m of the reference's chainage, the median vertical error of bed
points (no deposit on them in either epoch) and of wall points, and the median
horizontal error of wall points (and its part along the channel); then the rms
over the reaches of the bed's and walls' vertical medians and the walls'
horizontal ones. numpy, scipy and laspy (the project's Python, target/python)."""
import os
import sys

import laspy
import numpy as np
from scipy.spatial import cKDTree

SAMPLE = 400_000


def read(case, out, epoch, name):
    las = laspy.read(os.path.join(out, name))
    p = np.c_[las.x, las.y, las.z]
    base = os.path.join(case, "truth", f"{epoch}_points_true")
    if os.path.exists(base + ".laz"):
        z = laspy.read(base + ".laz")
        t = np.c_[z.x, z.y, z.z]
        # part: 0 bed, 1 wall, 2 hillslope
        on = np.asarray(z["part"]).astype(int)
        on = np.where(on == 2, 3, on)
        h = np.asarray(z["deposit_m"])
    else:
        z = np.load(base + ".npz")
        t = z["xyz"] + z["origin"]
        # gullygen's classes: 0 bed, 1 and 2 wall, 3 hillslope, 4 boulder
        on = np.where(z["cls"] == 2, 1, z["cls"])
        h = z["h"]
    if len(t) != len(p):
        sys.exit(f"{name}: {len(p)} points against {len(t)} true ones")
    return p, t, on, h


def main():
    case, out = sys.argv[1], sys.argv[2]
    cmp = sorted(os.listdir(os.path.join(out, "comparisons")))[0]
    a, b = cmp.split("__")
    pa, ta, _, ha = read(case, out, a, os.path.join("epochs", a, "map_corrected.laz"))
    pb, tb, cb, hb = read(case, out, b, os.path.join("comparisons", cmp, "map_to_aligned.laz"))
    ea = pa - ta
    rng = np.random.default_rng(1)
    keep = rng.choice(len(pb), min(SAMPLE, len(pb)), replace=False)
    pb, tb, cb, hb = pb[keep], tb[keep], cb[keep], hb[keep]
    tree = cKDTree(ta)
    dist, idx = tree.query(tb, k=8, distance_upper_bound=0.5)
    ok = np.isfinite(dist)
    n = ok.sum(1)
    has = n >= 3
    safe = np.where(ok, idx, 0)
    ef = (ea[safe] * ok[..., None]).sum(1) / np.maximum(n, 1)[:, None]
    # the reference's deposit thickness at the same place: bed with no deposit in either epoch
    hf = (ha[safe] * ok).sum(1) / np.maximum(n, 1)
    err = (pb - tb) - ef
    tr = np.loadtxt(os.path.join(out, "epochs", a, "trajectory_smoothed.csv"), delimiter=",", skiprows=1)
    k = cKDTree(tr[:, 1:3]).query(tb[:, :2])[1].clip(1, len(tr) - 2)
    d = tr[k + 1, 1:3] - tr[k - 1, 1:3]
    d /= np.linalg.norm(d, axis=1)[:, None]
    st = tr[k, 0] + ((tb[:, :2] - tr[k, 1:3]) * d).sum(1)
    bed = has & (cb == 0) & (hb < 0.02) & (hf < 0.02)
    wall = has & (cb == 1) & (hb < 0.02) & (hf < 0.02)
    rows = []
    for s0 in np.arange(0, st.max(), 50.0):
        m = (st >= s0) & (st < s0 + 50.0)
        mb, mw = m & bed, m & wall
        if mb.sum() < 200 or mw.sum() < 200:
            continue
        h = np.median(err[mw, :2], 0)
        along = np.median((err[mw, :2] * d[mw]).sum(1))
        rows.append((s0, np.median(err[mb, 2]), np.median(err[mw, 2]), np.hypot(*h), along))
        print(f"  {s0:5.0f}-{s0 + 50:5.0f} m: bed vertical {rows[-1][1]:+.3f} m, walls vertical {rows[-1][2]:+.3f} m, "
              f"walls horizontal {rows[-1][3]:.3f} m ({along:+.3f} along the channel; {mb.sum()} and {mw.sum()} points)")
    r = np.array(rows)
    if not len(r):
        sys.exit("no reach with both bed and wall points")
    rms = lambda v: float(np.sqrt((v**2).mean()))
    print(f"{a} -> {b}: {len(r)} reaches of 50 m; rms over them of the median error: bed vertical {rms(r[:, 1]):.3f} m "
          f"(worst {np.abs(r[:, 1]).max():.3f}), walls vertical {rms(r[:, 2]):.3f} m (worst {np.abs(r[:, 2]).max():.3f}), "
          f"walls horizontal {rms(r[:, 3]):.3f} m (worst {r[:, 3].max():.3f}), "
          f"walls along the channel {rms(r[:, 4]):.3f} m (worst {np.abs(r[:, 4]).max():.3f}); "
          f"mean over them: bed vertical {r[:, 1].mean():+.3f} m")


main()
