"""Score an `ascdams run` of an `ascdams synth` pair against its truth.json, as
../shared/gullygen/score.py scores a gullygen case (the same thresholds: net within
10 % or 30 m3, erosion and deposition within 15 %, each true deposit over 100 m3
within 15 % in every epoch where it exists and its migration within 1 m, no other
body over 100 m3 outside the aggradation reach; the correction's end point within
0.5 % of the start-end displacement).

    python3 benches/score_synth.py SYNTH_DIR OUT_DIR

Prints one line per finding; the last line is the verdict. Exit 0 when all hold.
"""
import csv, glob, json, math, os, sys


def truth_comparison(t):
    """The comparison's truth of a truth.json: synth's (`comparisons`) or gullygen's
    (`comparison`)."""
    if 'comparison' in t:
        return t['comparison']
    c = t['comparisons']
    return list(c.values())[0] if isinstance(c, dict) else c[0]


def true_trajectory_csv(case, truth, epoch):
    """The true walk's CSV of an epoch of a truth.json: synth's (its epoch's
    `true_trajectory`) or gullygen's (truth/<epoch>_trajectory_true.csv)."""
    t = truth['epochs'][epoch]
    name = t['true_trajectory'] if 'true_trajectory' in t else os.path.join('truth', f'{epoch}_trajectory_true.csv')
    return os.path.join(case, name)


def aggradation_range(truth):
    """The aggradation reach's [first, last] station of a comparison's truth: synth's
    (`aggradation_station_m`) or gullygen's (`aggradation.station_m`); [None, None]
    where there is none."""
    return truth.get('aggradation_station_m') or (truth.get('aggradation') or {}).get('station_m') or [None, None]


def rel(a, b):
    return 100 * abs(a - b) / abs(b) if b else float('nan')


def dbadc(synth, out, epoch, t):
    c = json.load(open(os.path.join(out, 'epochs', epoch, 'correction.json')))
    s, e = t['trajectory_start'], t['trajectory_end']
    disp = math.hypot(e[0] - s[0], e[1] - s[1])
    end = c['trajectory_end']
    err = math.hypot(end[0] - e[0], end[1] - e[1])
    with open(os.path.join(synth, t['true_trajectory'])) as f:
        true = [(float(r['x']), float(r['y']), float(r['z'])) for r in csv.DictReader(f)]
    with open(os.path.join(out, 'epochs', epoch, 'trajectory.csv')) as f:
        est = [(float(r['x']), float(r['y']), float(r['z'])) for r in csv.DictReader(f)]
    dz = []
    for (x, y, z) in est[:: max(1, len(est) // 400)]:
        q = min(true, key=lambda q: (q[0] - x) ** 2 + (q[1] - y) ** 2)
        dz.append(z - q[2])
    rmse = math.sqrt(sum(v * v for v in dz) / len(dz))
    print(f"{epoch}: end-point error {err:.2f} m = {100 * err / disp:.2f}% of {disp:.0f} m; f_h {c['f_h']:.4f} (truth mean {t['f_h']:.4f}); elevation rmse {rmse:.2f} m")
    return 100 * err / disp <= 0.5


def change(out, truth):
    s = json.load(open(glob.glob(os.path.join(out, 'comparisons', '*', 'summary.json'))[0]))
    if not s['registration']['ok']:
        print('registration failed: no volumes')
        return False
    net, ero, dep = (rel(s[k], truth[k]) for k in ('net_m3', 'erosion_m3', 'deposition_m3'))
    print(f"net {s['net_m3']:.1f} (truth {truth['net_m3']:.1f}, {net:.1f}%), erosion {s['erosion_m3']:.1f} (truth {truth['erosion_m3']:.1f}, {ero:.1f}%), deposition {s['deposition_m3']:.1f} (truth {truth['deposition_m3']:.1f}, {dep:.1f}%)")
    # (a repeat survey: no true change; within 30 m3 each)
    close = lambda k, pct: rel(s[k], truth[k]) <= pct or abs(s[k] - truth[k]) <= 30
    ok = close('net_m3', 10) and close('erosion_m3', 15) and close('deposition_m3', 15)
    found = [f for f in s['deposits'] if f.get('station_m') is not None]
    right = wanted = 0
    for d in truth['deposits']:
        if max(d['volume_from_m3'], d['volume_to_m3']) <= 100:
            continue
        wanted += 1
        f = min(found, key=lambda f: abs(f['station_m'] - d['station_m']), default=None)
        if f is None or abs(f['station_m'] - d['station_m']) > 15:
            print(f"{d['name']}: not found")
            continue
        good = True
        for side in ('from', 'to'):
            tv, fv = d[f'volume_{side}_m3'], f.get(f'volume_{side}_m3') or 0.0
            good &= not (tv > 100 and rel(fv, tv) > 15) and not (tv == 0 and fv > 50)
        if d['migration_m'] is not None and d['volume_from_m3'] > 0 and d['volume_to_m3'] > 0:
            good &= f.get('migration_m') is not None and abs(f['migration_m'] - d['migration_m']) <= 1.0
        mig = f.get('migration_m')
        print(f"{d['name']}: truth {d['volume_from_m3']:.0f} -> {d['volume_to_m3']:.0f} m3, migration {d['migration_m'] if d['migration_m'] is None else round(d['migration_m'], 2)}; found {f['volume_from_m3']:.0f} -> {f['volume_to_m3']:.0f} m3, migration {None if mig is None else round(mig, 2)}{'' if not f.get('baseline_poor') else ' (baseline flagged poor)'}: {'ok' if good else 'off'}")
        right += good
    a0, a1 = truth['aggradation_station_m']
    false = [f for f in found if max(f['volume_from_m3'], f['volume_to_m3']) > 100
             and all(abs(f['station_m'] - d['station_m']) > 15 for d in truth['deposits'])
             and not a0 - 10 <= f['station_m'] <= a1 + 10]
    if false:
        print(f"bodies that are no deposit: {len(false)}: " + ', '.join(f"{f['station_m']:.0f} m ({f['volume_from_m3']:.0f} -> {f['volume_to_m3']:.0f} m3{', flagged' if f.get('baseline_poor') else ''})" for f in false))
    reg = s['registration']
    print(f"registration: median {reg['median_m']:.3f} m, 90th percentile {reg['p90_m']:.3f} m, worst reach median {max(r['median_m'] for r in reg['reaches'] if r['median_m'] == r['median_m']):.3f} m, unreliable {reg['unreliable_ranges_m']}")
    ok &= right == wanted and not false
    print(f"net err {net:.1f}%, erosion {ero:.1f}%, deposition {dep:.1f}%, deposits right {right}/{wanted}, false bodies {len(false)}")
    return ok


if __name__ == '__main__':
    if len(sys.argv) != 3:
        print(__doc__)
        sys.exit(2)
    synth, out = sys.argv[1:]
    t = json.load(open(os.path.join(synth, 'truth.json')))
    ok = all([dbadc(synth, out, e, v) for e, v in t['epochs'].items()])
    # (`process` alone: the correction only)
    if os.path.isdir(os.path.join(out, 'comparisons')):
        ok &= change(out, truth_comparison(t))
    print('holds' if ok else 'short')
    sys.exit(0 if ok else 1)
