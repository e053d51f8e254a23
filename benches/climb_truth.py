"""The corrected walk's climb against the truth's, beside the standard uncertainty
`correction.json` states for it (`elevation_uncertainty_m`). For each epoch of a
gullygen case (truth/<epoch>_trajectory_true.csv) or an `ascdams synth` one (its
truth.json's `true_trajectory`): the climb from the first keyframe to the last of
OUT/epochs/<epoch>/trajectory.csv less the true walk's, and its rms along the walk.

    python3 benches/climb_truth.py CASE_DIR OUT_DIR
"""
import csv, json, math, os, sys

from score_synth import true_trajectory_csv

case, out = sys.argv[1], sys.argv[2]
truth = json.load(open(os.path.join(case, 'truth.json')))


def heights(path):
    with open(path) as f:
        return [float(r['z']) for r in csv.DictReader(f)]


for e in sorted(truth['epochs']):
    true_csv = true_trajectory_csv(case, truth, e)
    if not os.path.exists(os.path.join(out, 'epochs', e, 'trajectory.csv')):
        continue
    got, true = heights(os.path.join(out, 'epochs', e, 'trajectory.csv')), heights(true_csv)
    off = [(g - got[0]) - (z - true[0]) for g, z in zip(got, true)]
    c = json.load(open(os.path.join(out, 'epochs', e, 'correction.json')))
    sigma = c.get('elevation_uncertainty_m')
    w = c.get('weather_fit') or {}
    print(
        f'{e}: climb off by {off[-1]:+.2f} m at the end (rms {math.sqrt(sum(v * v for v in off) / len(off)):.2f} m); '
        f'stated ±{sigma:.2f} m, {abs(off[-1]) / sigma:.2f} of it; {c["vertical_source"]}, weather used {w.get("used")}'
    )
