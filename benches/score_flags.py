"""What the tool says it does not know, against the truth, for an `ascdams run` of
an `ascdams synth` pair or a gullygen case:
- per epoch, the corrected end's miss of the true end against the uncertainty the
  correction states there (correction.json keyframe_horizontal_uncertainty_m, 1 sigma);
- which reported bodies carry `baseline_poor`: the true deposits (should be none),
  and the bodies that are no deposit (over and under 100 m3; should be all); and
  how many bodies are set apart as no deposit found (`uncertain_bodies`);
- each true deposit's migration (where it lies in both epochs) against the
  uncertainty stated for it (`migration_uncertainty_m`, about 1 sigma);
- which lie where the registration check fails (`registration_unreliable`), the same
  way, and how many of the check's reaches fail, and how many of those because
  fits as good as each other lie apart (`ambiguous`).

    python3 benches/score_flags.py CASE_DIR OUT_DIR
"""
import glob, json, math, os, sys

from score_synth import aggradation_range, truth_comparison

case, out = sys.argv[1:3]
t = json.load(open(os.path.join(case, 'truth.json')))
for e, te in t['epochs'].items():
    c = json.load(open(os.path.join(out, 'epochs', e, 'correction.json')))
    sig = c.get('keyframe_horizontal_uncertainty_m') or [float('nan')]
    end, true = c['trajectory_end'], te['trajectory_end']
    miss = math.hypot(end[0] - true[0], end[1] - true[1])
    print(f"{e}: end miss {miss:.2f} m, stated sigma there {sig[-1]:.2f} m ({miss / sig[-1]:.1f} sigma)")
truth = truth_comparison(t)
found = glob.glob(os.path.join(out, 'comparisons', '*', 'summary.json'))
if not found:
    sys.exit(0)
s = json.load(open(found[0]))
agg = aggradation_range(truth)
for key in ['baseline_poor', 'unreliable']:
    true_flagged = true_n = big_flagged = big_n = small_flagged = small_n = 0
    for f in s['deposits']:
        real = any(abs(f['station_m'] - d['station_m']) <= 15 for d in truth['deposits'])
        if agg[0] is not None and agg[0] - 10 <= f['station_m'] <= agg[1] + 10:
            continue
        flagged = bool(f.get(key))
        if real:
            true_n += 1; true_flagged += flagged
        elif max(f['volume_from_m3'], f['volume_to_m3']) > 100:
            big_n += 1; big_flagged += flagged
        else:
            small_n += 1; small_flagged += flagged
    print(f"{key}: true deposits {true_flagged} of {true_n}; bodies that are no deposit, over 100 m3 {big_flagged} of {big_n}, under {small_flagged} of {small_n}")
# the bodies set apart as no deposit found (uncertain_bodies): near a true deposit
# (should be none, or fragments of one reported beside them), and the others
apart = s.get('uncertain_bodies', [])
near = sum(any(abs(f['station_m'] - d['station_m']) <= 15 for d in truth['deposits']) for f in apart)
print(f"set apart: {len(apart)} bodies, {near} of them within 15 m of a true deposit")
reaches = s['registration']['reaches']
failing = [r for r in reaches if not r['ok']]
print(f"registration check: {len(failing)} of {len(reaches)} reaches fail, {sum(bool(r.get('ambiguous')) for r in failing)} of them ambiguous")
# the stated 95 % uncertainties against the truth's budget
for k in ('net', 'erosion', 'deposition'):
    v, u, tv = s[f'{k}_m3'], s[f'{k}_uncertainty_m3'], truth[f'{k}_m3']
    print(f"{k}: {v:.0f} +- {u:.0f} m3, truth {tv:.0f}: {'covered' if abs(v - tv) <= u else 'NOT covered'}")
# the aggradation reach as the DoD reads it: its 10-m reaches' deposition from 5 m
# before to 5 m after it (what lies there beside the sheet is counted too)
vol = truth.get('aggradation_volume_m3')
if vol is None:
    vol = (truth.get('aggradation') or {}).get('volume_m3')
if vol and agg[0] is not None:
    got = sum(r['deposition_m3'] for r in s['budget_along_chainage']
              if r['station_to_m'] > agg[0] - 5 and r['station_from_m'] < agg[1] + 5)
    print(f"aggradation reach {agg[0]:.0f}-{agg[1]:.0f} m: DoD deposition {got:.0f} m3, truth {vol:.0f} ({100 * (got - vol) / vol:+.1f} %)")
# each true deposit's migration against the uncertainty the tool states for it, from
# the found deposit nearest in chainage (within 15 m) that lies in both epochs
for d in truth['deposits']:
    if d.get('migration_m') is None or d.get('in_overlap') is False:
        continue
    both = [f for f in s['deposits'] if f.get('migration_m') is not None and abs(f['station_m'] - d['station_m']) <= 15]
    if not both:
        print(f"migration {d.get('name') or d.get('id')}: true {d['migration_m']:.2f} m, not found in both epochs")
        continue
    f = min(both, key=lambda f: abs(f['station_m'] - d['station_m']))
    m, u, tm = f['migration_m'], f.get('migration_uncertainty_m'), d['migration_m']
    k = abs(m - tm) / u if u else float('nan')
    print(f"migration {d.get('name') or d.get('id')}: true {tm:.2f} m, found {m:.2f} +- {u:.2f} m ({k:.1f} sigma)")
