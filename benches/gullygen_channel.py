"""Are the corrected keyframes inside the gully's true channel? For each epoch of a
gullygen case, every keyframe of OUT/epochs/<epoch>/trajectory.csv (and of the true
walk, truth/<epoch>_trajectory_true.csv, for comparison) is placed on the true
centreline (truth/centreline.csv: s, x, y, z_bed, bed_width) and its distance beyond
the bed's edge, |n| - bed_width / 2, is measured. The DOM's channel mask, which the
tool's own `outside_channel` check uses, misses bed in a wall's shadow, so it cannot
judge this; the truth can.

    python3 benches/gullygen_channel.py CASE_DIR OUT_DIR [EPOCH,EPOCH]

Prints, per epoch: keyframes, how many lie beyond the bed's edge and by how much at
most, for the corrected walk and for the true one; the corrected keyframes' error
across the channel (corrected less true, to the true centreline's left: the mean
over the walk's middle half) and their horizontal rms error; and the tool's own
mask check with the footprint's `across_m`.
"""
import csv, json, os, sys

import numpy as np

case, out = sys.argv[1], sys.argv[2]
epochs = sys.argv[3].split(',') if len(sys.argv) > 3 else sorted(json.load(open(os.path.join(case, 'truth.json')))['epochs'])


def read(path, cols):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return np.array([[float(r[c]) for c in cols] for r in rows])


line = read(os.path.join(case, 'truth', 'centreline.csv'), ['s', 'x', 'y', 'bed_width'])
seg_a, seg_b = line[:-1, 1:3], line[1:, 1:3]
seg_d = seg_b - seg_a
seg_len2 = (seg_d ** 2).sum(1)


def beyond_bed(xy):
    """Each point's distance beyond the bed's edge (negative inside), at its nearest
    place on the centreline, and the centreline's left normal there."""
    res = np.empty(len(xy))
    left = np.empty((len(xy), 2))
    for i, p in enumerate(xy):
        f = np.clip(((p - seg_a) * seg_d).sum(1) / seg_len2, 0.0, 1.0)
        foot = seg_a + f[:, None] * seg_d
        d = np.hypot(*(p - foot).T)
        k = int(np.argmin(d))
        width = line[k, 3] + f[k] * (line[k + 1, 3] - line[k, 3])
        res[i] = d[k] - width / 2
        left[i] = np.array([-seg_d[k, 1], seg_d[k, 0]]) / np.sqrt(seg_len2[k])
    return res, left


print(f'{"epoch":8} {"walk":9} {"keyframes":>9} {"beyond bed":>10} {"farthest m":>10} {"inside by, median m":>19}')
for e in epochs:
    walks = {
        'corrected': read(os.path.join(out, 'epochs', e, 'trajectory.csv'), ['x', 'y']),
        'true': read(os.path.join(case, 'truth', f'{e}_trajectory_true.csv'), ['x', 'y']),
    }
    for name, xy in walks.items():
        b, left = beyond_bed(xy)
        print(f'{e:8} {name:9} {len(b):9d} {int((b > 0).sum()):10d} {max(b.max(), 0.0):10.2f} {-np.median(b):19.2f}')
    err = walks['corrected'] - walks['true']
    n = len(err)
    across = (err * left)[n // 4 : 3 * n // 4].sum(1).mean()
    rms = np.sqrt((err ** 2).sum(1).mean())
    c = json.load(open(os.path.join(out, 'epochs', e, 'correction.json')))
    fp = (c.get('footprint') or {}).get('across_m')
    print(f'{e:8} error across the channel {across:+.2f} m (middle half), horizontal rms {rms:.2f} m; '
          f'the tool\'s mask check {c.get("outside_channel")}, footprint across_m {fp}')
