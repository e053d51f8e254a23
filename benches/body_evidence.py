"""Each body a comparison reports, deposits and those set apart (`uncertain_bodies`),
with the evidence it stands on, against the truth of an `ascdams synth` pair or a
gullygen case: its station, each epoch's volume and baseline uncertainty, the
larger ratio of the two over the epochs it lies in, whether it is flagged
`baseline_poor`, and what it lies near in the truth (a true deposit within 15 m of
chainage, as score.py matches them, the aggradation reach, or nothing: FALSE).

    python3 benches/body_evidence.py CASE_DIR OUT_DIR
"""
import glob, json, os, sys

from score_synth import aggradation_range, truth_comparison

case, out = sys.argv[1:3]
truth = truth_comparison(json.load(open(os.path.join(case, 'truth.json'))))
s = json.load(open(glob.glob(os.path.join(out, 'comparisons', '*', 'summary.json'))[0]))
agg = aggradation_range(truth)


def where(st):
    near = [t for t in truth['deposits'] if abs(st - t['station_m']) <= 15]
    if near:
        t = near[0]
        return f"true {t.get('id', t.get('name', '?'))} ({t['volume_from_m3']:.0f} -> {t['volume_to_m3']:.0f} m3)"
    if agg[0] is not None and agg[0] - 10 <= st <= agg[1] + 10:
        return 'aggradation reach'
    return 'FALSE'


def ratio(v, u):
    return v / u if u > 0 else float('inf')


for key, what in (('deposits', 'deposit'), ('uncertain_bodies', 'set apart')):
    for f in s.get(key, []):
        vf, vt = f['volume_from_m3'], f['volume_to_m3']
        uf, ut = f['baseline_uncertainty_from_m3'], f['baseline_uncertainty_to_m3']
        r = max(ratio(vf, uf) if f['centroid_from'] else 0.0, ratio(vt, ut) if f['centroid_to'] else 0.0)
        print(
            f"{what:9} {f['station_m']:7.1f} m  {vf:6.0f} ± {uf:<4.0f} -> {vt:6.0f} ± {ut:<4.0f} m3"
            f"  volume / uncertainty {r:5.2f}  poor {str(f['baseline_poor']):5}  {where(f['station_m'])}"
        )
