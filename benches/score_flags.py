"""What the tool says it does not know, against the truth, for an `ascdams run` of
an `ascdams synth` pair or a gullygen case:
- per epoch, the corrected end's miss of the true end against the uncertainty the
  correction states there (correction.json keyframe_horizontal_uncertainty_m, 1 sigma);
- which reported bodies carry `baseline_poor`: the true deposits (should be none),
  and the bodies that are no deposit (over and under 100 m3; should be all);
- which lie where the registration check fails (`registration_unreliable`), the same
  way, and how many of the check's reaches fail, and how many of those because
  fits as good as each other lie apart (`ambiguous`).

    python3 benches/score_flags.py CASE_DIR OUT_DIR
"""
import glob, json, math, os, sys

from score_synth import truth_comparison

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
agg = truth.get('aggradation_station_m') or (truth.get('aggradation') or {}).get('station_m') or [None, None]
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
reaches = s['registration']['reaches']
failing = [r for r in reaches if not r['ok']]
print(f"registration check: {len(failing)} of {len(reaches)} reaches fail, {sum(bool(r.get('ambiguous')) for r in failing)} of them ambiguous")
