"""A comparison's deposit thickness and its DoD against gullygen's true fields, and
its DEM and baseline against gullygen's true surface across the gully.

    python3 benches/gullygen_truth.py dod CASE SEED OUT_DIR
    python3 benches/gullygen_truth.py deposits CASE SEED OUT_DIR
    python3 benches/gullygen_truth.py section CASE SEED OUT_DIR S [S ...]

OUT_DIR is the `ascdams run` output of a gullygen case (`gullygen.py --case CASE
--seed SEED`, beside the checkout in ../shared), compared with ASCDAMS_DEBUG=1 so that
`thickness_from.tif` and `thickness_to.tif` are there (`dod` needs only the
comparison's `dod.tif` and `dod_lod.tif`); gdal_translate reads them.
The true fields are gullygen's own (`build_changes`, rebuilt from the seed).

The corrected maps lie metres off the world (the correction's own error), so
- `dod` shifts each true change (a deposit's to − from, the aggradation sheet) onto
  the DoD by the best overlap (±12 m), and splits its true volume into what lies in
  cells not compared and within their level of detection, beside what the DoD
  counted inside its footprint and, within 6 m of it, outside (the level of
  detection alone: the DoD's patch coherence is not redone);
- `deposits` shifts each true deposit onto the found thickness by the best
  overlap (±12 m) and splits what was found into inside and outside the true
  footprint;
- `section` fits one shift (x, y and z) of the February DEM onto the true
  surface over the sections' reach, and prints, across the gully at each
  centreline station S, the true surface, the DEM and the baseline (the DEM less
  the thickness found), in m above the true bed.
"""
import glob, os, sys
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..', '..', 'shared', 'gullygen'))
import gullygen as G  # noqa: E402
from grids import read_grid  # noqa: E402


def sample(grid, x, y):
    a, x0, y1, cell = grid
    c = np.floor((x - x0) / cell).astype(int)
    r = np.floor((y1 - y) / cell).astype(int)
    ok = (c >= 0) & (r >= 0) & (c < a.shape[1]) & (r < a.shape[0])
    out = np.full(np.shape(x), np.nan)
    out[ok] = a[r[ok], c[ok]]
    return out


def centres(grid):
    a, x0, y1, cell = grid
    x = x0 + (np.arange(a.shape[1]) + 0.5) * cell
    y = y1 - (np.arange(a.shape[0]) + 0.5) * cell
    return np.meshgrid(x - G.E0, y - G.N0)


def model(case, seed):
    gp = G.GEOMS[G.CASES[case]['geom']]
    r_geom = [np.random.default_rng(x) for x in np.random.SeedSequence(seed).spawn(6)][0]
    g = G.Gully(gp, r_geom)
    deps, aggr = G.build_changes(g, gp, r_geom)
    return g, deps, aggr


def comparison(out):
    return glob.glob(os.path.join(out, 'comparisons', '*'))[0]


def best_overlap(X, Y, box, ev, found):
    """The shift (dx, dy) of a true field `ev(x, y)` over the box (x0, y0, x1, y1),
    widened by 6 m, that best overlaps `found` (by the sum of their product): ±12 m
    at 1 m, then ±1 m at 0.25 m about the best; with the box's cells there and the
    field's values on them."""
    x0, y0, x1, y1 = box

    def overlap(dx, dy):
        m = (X - dx > x0 - 6) & (X - dx < x1 + 6) & (Y - dy > y0 - 6) & (Y - dy < y1 + 6)
        return m, ev(X[m] - dx, Y[m] - dy)

    best = (-np.inf, 0.0, 0.0)
    for step, span, about in ((1.0, 12.0, (0.0, 0.0)), (0.25, 1.0, None)):
        about = about or best[1:]
        for dx in np.arange(about[0] - span, about[0] + span + 1e-9, step):
            for dy in np.arange(about[1] - span, about[1] + span + 1e-9, step):
                m, t = overlap(dx, dy)
                score = float((t * found[m]).sum())
                if score > best[0]:
                    best = (score, dx, dy)
    m, t = overlap(best[1], best[2])
    return best[1], best[2], m, t


def deposits(case, seed, out):
    _, deps, _ = model(case, seed)
    for k, epoch in enumerate(G.EPOCHS):
        grid = read_grid(os.path.join(comparison(out), f"thickness_{('from', 'to')[k]}.tif"))
        X, Y = centres(grid)
        found = np.nan_to_num(grid[0])
        area = grid[3] ** 2
        for d in deps:
            f = d.f[epoch]
            if f is None or not f.pieces:
                continue
            (x0, y0), (x1, y1) = f.bbox()
            dx, dy, m, t = best_overlap(X, Y, (x0, y0, x1, y1), f.eval, found)
            fo = found[m]
            inside = t > 0
            print(f"{d.id} {epoch} (shift {dx:+.2f} {dy:+.2f} m): true {t.sum() * area:6.1f} m³, "
                  f"found {fo.sum() * area:6.1f}; inside its footprint {fo[inside].sum() * area:6.1f} "
                  f"(short {np.clip(t - fo, 0, None)[inside].sum() * area:5.1f}, over "
                  f"{np.clip(fo - t, 0, None)[inside].sum() * area:5.1f}), outside "
                  f"{fo[~inside].sum() * area:5.1f} on {int((fo[~inside] > 0).sum())} cells")


def section(case, seed, out, stations):
    g, _, _ = model(case, seed)
    dem = read_grid(os.path.join(out, 'epochs', G.EPOCHS[0], 'dem.tif'))
    thick = read_grid(os.path.join(comparison(out), 'thickness_from.tif'))

    def world(s, n):
        x, y = g.xy(s)
        _, (nx, ny) = g.TN(s)
        return x + n * nx + G.E0, y + n * ny + G.N0

    lo, hi = min(stations) - 40.0, max(stations) + 40.0
    S, N = [v.ravel() for v in np.meshgrid(np.linspace(lo, hi, 60), np.linspace(-25, 25, 40))]
    xw, yw = world(S, N)
    zt = g.top_z(S, N)
    best = None
    for dx in np.arange(-10, 10.01, 0.5):
        for dy in np.arange(-10, 10.01, 0.5):
            d = sample(dem, xw + dx, yw + dy) - zt
            d = d[np.isfinite(d)]
            if len(d) < 500:
                continue
            dz = np.median(d)
            spread = np.median(np.abs(d - dz))
            if best is None or spread < best[0]:
                best = (spread, dx, dy, dz)
    spread, dx, dy, dz = best
    print(f"February DEM onto the true surface: shift {dx:+.1f} {dy:+.1f} m, {dz:+.2f} m up (median |misfit| {spread:.2f} m)")
    for st in stations:
        n = np.arange(-16.0, 16.01, 1.0)
        s = np.full(n.shape, float(st))
        xw, yw = world(s, n)
        bed = float(g.zbed(st))
        true = g.top_z(s, n) - bed
        z = sample(dem, xw + dx, yw + dy) - dz - bed
        t = sample(thick, xw + dx, yw + dy)
        base = z - np.nan_to_num(t)
        q = [float(g.undercut(np.array([float(st)]), sd)[0][0]) for sd in (1, -1)]
        print(f"s {st} m: half-width {0.5 * float(g.width(st)):.1f} m, undercut left {q[0]:.2f} right {q[1]:.2f}")
        for label, v in (('n', n), ('true', true), ('dem', z), ('base', base)):
            print(f"  {label:5}" + ''.join(f"{x:7.2f}" if label != 'n' else f"{x:7.0f}" for x in v))


def dod(case, seed, out):
    """Per true change (each deposit, the aggradation sheet): the DoD's volume inside
    its footprint against the truth, and where the rest went: cells not compared,
    cells within their level of detection, cells counted."""
    g, deps, ag = model(case, seed)
    c = comparison(out)
    grid = read_grid(os.path.join(c, 'dod.tif'))
    lod = read_grid(os.path.join(c, 'dod_lod.tif'))[0]
    X, Y = centres(grid)
    dz = grid[0]
    area = grid[3] ** 2
    e0, e1 = G.EPOCHS
    fields = []
    for d in deps:
        f1, f2 = d.f[e0], d.f[e1]
        boxes = [f.bbox() for f in (f1, f2) if f is not None and f.pieces]
        if not boxes:
            continue
        x0 = min(b[0][0] for b in boxes); y0 = min(b[0][1] for b in boxes)
        x1 = max(b[1][0] for b in boxes); y1 = max(b[1][1] for b in boxes)
        ev = lambda x, y, f1=f1, f2=f2: ((f2.eval(x, y) if f2 is not None and f2.pieces else 0.0)
                                         - (f1.eval(x, y) if f1 is not None and f1.pieces else 0.0))
        fields.append((d.id, (x0, y0, x1, y1), ev))
    xa, ya = g.xy(np.array([ag.s0, ag.s1]))
    hw = 0.5 * float(np.max(g.width(np.linspace(ag.s0, ag.s1, 50))))

    def ev_aggr(x, y):
        s, n = g.sn_of_xy(x, y)[:2]
        return ag.eval_sn(s, n)
    fields.append(('aggr', (min(xa) - hw - 10, min(ya) - hw - 10, max(xa) + hw + 10, max(ya) + hw + 10), ev_aggr))
    tot = np.zeros(6)
    found = np.nan_to_num(dz)
    for name, box, ev in fields:
        dx, dy, m, t = best_overlap(X, Y, box, ev, found)
        fo, lo = dz[m], lod[m]
        inside = np.abs(t) > 0.005
        comp = np.isfinite(fo) & np.isfinite(lo)
        beyond = comp & (np.abs(np.nan_to_num(fo)) > np.nan_to_num(lo))
        for sign, label in ((1, 'dep'), (-1, 'ero')):
            tt = np.clip(sign * t, 0, None) * area
            ff = np.clip(sign * np.nan_to_num(fo), 0, None) * area
            sel = inside & (sign * t > 0)
            r = np.array([tt.sum(), tt[sel & ~comp].sum(), tt[sel & comp & ~beyond].sum(),
                          ff[sel & beyond].sum(), ff[~inside & beyond].sum(), ff[sel & comp & ~beyond].sum()])
            if r[0] < 5:
                continue
            tot += r
            print(f"{name:6} {label} (shift {dx:+.1f} {dy:+.1f}): true {r[0]:6.1f}; of it not compared "
                  f"{r[1]:5.1f}, within LoD {r[2]:5.1f} (found there {r[5]:5.1f}); counted inside {r[3]:6.1f}, outside {r[4]:5.1f}")
    print(f"all    true {tot[0]:6.1f}; not compared {tot[1]:5.1f}, within LoD {tot[2]:5.1f}; counted inside {tot[3]:6.1f}, outside {tot[4]:5.1f}")


if __name__ == '__main__':
    mode, case, seed, out = sys.argv[1:5]
    if mode == 'deposits':
        deposits(case, int(seed), out)
    elif mode == 'dod':
        dod(case, int(seed), out)
    else:
        section(case, int(seed), out, [float(s) for s in sys.argv[5:]])
