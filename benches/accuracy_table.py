"""The tables of docs/accuracy.md from what benches/accuracy.sh left in its work
folder (the *.score files and the runs' summary.json):

    python3 benches/accuracy_table.py /tmp/ascdams-accuracy
"""
import glob, json, os, re, sys

work = sys.argv[1]
EPOCHS = ('2023-02', '2023-11')


def read(name):
    p = os.path.join(work, name + '.score')
    return open(p).read() if os.path.exists(p) else None


def ends(text):
    """{epoch: (end %, elevation rmse)} from score lines."""
    out = {}
    for e, pct in re.findall(r'^(\S+): end-point error [\d.]+ m = ([\d.]+)%', text, re.M):
        out[e] = [float(pct), None]
    for e, r in re.findall(r'^(\S+): end-point error .*rmse ([\d.]+) m', text, re.M):
        out[e][1] = float(r)
    return out


def sigmas(text):
    return {e: (float(m), float(s)) for e, m, s in re.findall(r'^(\S+): end miss ([\d.]+) m, stated sigma there ([\d.]+) m', text, re.M)}


def pair(d, f=lambda v: f'{v:.2f}'):
    return ' / '.join(f(d[e]) if e in d and d[e] is not None else '–' for e in EPOCHS)


cases = [(f'seed{s}', f'`synth --seed {s}`') for s in (1, 3, 7)] + [('repeat1', '`synth --seed 1 --no-change`')]
cases += [(f'{k}{s}', f'gullygen `{k}` {s}') for k, ss in (('paper', (1, 2, 3)), ('steep', (7, 8, 9)), ('nobaro', (1,))) for s in ss]

print('### The correction (DBADC)\n')
print('End-point error in % of the start–end displacement (February / November); synth catalogues and gullygen `nobaro` give the end point, the other gullygen cases have a barometer and no end point. The miss at the end is the distance of the corrected last keyframe from the true one, beside the horizontal uncertainty (1σ) the correction states there.\n')
print('| case | end-point error (%) | elevation RMSE (m) | miss at the end (σ stated there), m | one control point halfway (%) | two, a third and two thirds along (%) |')
print('|---|---|---|---|---|---|')
for name, label in cases + [(f'noend{s}', f'`synth --seed {s}`, end point removed') for s in (1, 3, 7)]:
    t = read(name)
    if t is None:
        continue
    e, sg = ends(t), sigmas(t)
    one, two = read(name + '.cp1'), read(name + '.cp')
    print(f"| {label} | {pair({k: v[0] for k, v in e.items()})} | {pair({k: v[1] for k, v in e.items()})} | "
          f"{pair(sg, lambda v: f'{v[0]:.1f} (σ {v[1]:.1f})')} | "
          f"{pair({k: v[0] for k, v in ends(one).items()}) if one else ''} | {pair({k: v[0] for k, v in ends(two).items()}) if two else ''} |")

print('\n### The change (compare)\n')
print('Tool (truth) in m³. "Deposits right": true deposits over 100 m³ found with their volume within 15 % in each epoch and their migration within 1 m; "false bodies": bodies over 100 m³ that are no deposit, outside the aggradation reach (of them, how many the report flags `baseline_poor`). Registration: median |distance| between the aligned epochs over the compared range, and the worst 50-m reach\'s median; against every map point\'s truth (`benches/registration_truth.py`): per 50-m reach the median error of the aligned later epoch\'s points against where the reference\'s map puts the same true place, on unchanged bed vertically and on walls along the channel; the rms over the reaches (the worst reach).\n')
print('| case | net | erosion | deposition | deposits right | deposit volumes: median / worst error (%) | false bodies (flagged) | true deposits flagged | registration median / worst reach (m) | registration against point truth: bed vertical / walls along the channel (m) |')
print('|---|---|---|---|---|---|---|---|---|---|')


def volume_errors(text):
    """|found − true| / true of every true deposit over 100 m³ in each epoch where it
    exists (score lines `... truth A -> B m3 ... found C -> D ...`)."""
    out = []
    for a, b, c, d in re.findall(r'truth ([\d.]+) ?-> ?([\d.]+) m3.*?found ([\d.]+) ?-> ?([\d.]+)', text):
        out += [abs(float(f) - float(t)) / float(t) for t, f in ((a, c), (b, d)) if float(t) > 100]
    return out


pooled = {'synth': [], 'gullygen': []}
for name, label in cases:
    t = read(name)
    if t is None:
        continue
    m = re.search(r'net ([-\d.]+) \(truth ([-\d.]+).*erosion ([-\d.]+) \(truth ([-\d.]+).*deposition ([-\d.]+) \(truth ([-\d.]+)', t)
    r = re.search(r'deposits right (\d+)/(\d+), false bodies (\d+)', t)
    f = re.search(r'baseline_poor: true deposits (\d+) of (\d+); bodies that are no deposit, over 100 m3 (\d+) of (\d+)', t)
    s = glob.glob(os.path.join(work, name + '.out', 'comparisons', '*', 'summary.json'))
    reg = json.load(open(s[0]))['registration'] if s else None
    worst = max((x['median_m'] for x in reg['reaches'] if x['median_m'] == x['median_m']), default=float('nan')) if reg else float('nan')
    if not m:
        print(f'| {label} | registration refused | | | | | | | |')
        continue
    rt = re.search(r'bed vertical ([\d.]+) m \(worst ([\d.]+)\).*walls along the channel ([\d.]+) m \(worst ([\d.]+)\)', t)
    rtcol = f'{rt.group(1)} ({rt.group(2)}) / {rt.group(3)} ({rt.group(4)})' if rt else ''
    v = [float(x) for x in m.groups()]
    ve = sorted(volume_errors(t))
    pooled['gullygen' if 'gullygen' in label else 'synth'] += ve
    vcol = f'{100 * ve[len(ve) // 2]:.1f} / {100 * ve[-1]:.1f}' if ve else ''
    print(f"| {label} | {v[0]:+.0f} ({v[1]:+.0f}) | {v[2]:.0f} ({v[3]:.0f}) | {v[4]:.0f} ({v[5]:.0f}) | {r.group(1)} of {r.group(2)} | "
          f"{vcol} | {r.group(3)} ({f.group(3) if f else '?'}) | {f.group(1) + ' of ' + f.group(2) if f else ''} | "
          f"{reg['median_m']:.3f} / {worst:.3f} | {rtcol} |")
print()
for k, ve in pooled.items():
    if ve:
        ve.sort()
        print(f'Deposit volumes on {k}, every true deposit over 100 m³ in each epoch where it exists ({len(ve)}): '
              f'mean |error| {100 * sum(ve) / len(ve):.1f} %, median {100 * ve[len(ve) // 2]:.1f} %, '
              f'{sum(e <= 0.15 for e in ve)} of {len(ve)} within 15 %.  ')
