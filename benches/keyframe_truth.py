"""Each corrected keyframe's horizontal miss of its true place against the
horizontal uncertainty the correction states for it (1 sigma). For each epoch of a
gullygen case (truth/<epoch>_trajectory_true.csv) or an `ascdams synth` one (its
truth.json's `true_trajectory`), from the keyframes of `process`
(OUT/epochs/<epoch>/trajectory.csv with correction.json's
`keyframe_horizontal_uncertainty_m`) or of `examples/correct_only` (OUT/<epoch>.csv,
its `sigma` column): the miss and sigma at the end, the largest miss / sigma along
the walk, and the share of keyframes within 1 and 2 sigma.

    python3 benches/keyframe_truth.py CASE_DIR OUT_DIR
"""
import csv, json, math, os, sys

from score_synth import true_trajectory_csv

case, out = sys.argv[1], sys.argv[2]
truth = json.load(open(os.path.join(case, 'truth.json')))


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


for e in sorted(truth['epochs']):
    true_csv = true_trajectory_csv(case, truth, e)
    processed = os.path.join(out, 'epochs', e, 'trajectory.csv')
    if os.path.exists(processed):
        got = rows(processed)
        sigma = json.load(open(os.path.join(out, 'epochs', e, 'correction.json'))).get('keyframe_horizontal_uncertainty_m')
    elif os.path.exists(os.path.join(out, f'{e}.csv')):
        got = rows(os.path.join(out, f'{e}.csv'))
        sigma = [float(r['sigma']) for r in got] if 'sigma' in got[0] else None
    else:
        continue
    true = rows(true_csv)
    if sigma is None or len(sigma) != len(got) or len(true) != len(got):
        print(f'{e}: no per-keyframe sigma, or keyframes that do not match the truth')
        continue
    miss = [math.hypot(float(g['x']) - float(r['x']), float(g['y']) - float(r['y'])) for g, r in zip(got, true)]
    # the start is where the correction begins, σ 0 when it is given exactly
    ratio = [m / s if s > 0 else (0.0 if m < 1e-6 else math.inf) for m, s in zip(miss, sigma)]
    k = max(range(len(ratio)), key=lambda i: ratio[i])
    n = len(ratio)
    print(
        f'{e}: end miss {miss[-1]:.2f} m, sigma {sigma[-1]:.2f} m ({ratio[-1]:.2f}); largest miss/sigma {ratio[k]:.2f} '
        f'(keyframe {k} of {n}: {miss[k]:.2f} m, sigma {sigma[k]:.2f}); within 1 sigma {sum(r <= 1 for r in ratio) / n:.0%}, '
        f'2 sigma {sum(r <= 2 for r in ratio) / n:.0%}; largest miss {max(miss):.2f} m'
    )
