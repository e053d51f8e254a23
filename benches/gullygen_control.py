"""Copy a gullygen case's catalogue with control points added: for each epoch, the
true position (truth/<epoch>_trajectory_true.csv) at the given fractions of the
walk's keyframes, tied to the keyframe's time, accuracy 0.5 m, as a GNSS fix or a
check dam read off the orthophoto would be. The survey files are referred to where
they are, not copied.

    python3 benches/gullygen_control.py CASE_DIR OUT_DIR 0.333,0.667
"""
import csv, os, re, sys

case, out, fracs = sys.argv[1], sys.argv[2], [float(v) for v in sys.argv[3].split(',') if v]
case = os.path.abspath(case)
os.makedirs(out, exist_ok=True)
cat = open(os.path.join(case, 'catalogue.toml')).read()
# the case's relative paths, made absolute
cat = re.sub(r'= "((?:20\d\d-\d\d|dom)/[^"]+)"', lambda m: f'= "{case}/{m.group(1)}"', cat)
head, *epochs = cat.split('[[epoch]]')
text = head
for block in epochs:
    eid = re.search(r'id\s*=\s*"([^"]+)"', block).group(1)
    with open(os.path.join(case, 'truth', f'{eid}_trajectory_true.csv')) as f:
        walk = [(float(r['time']), float(r['x']), float(r['y'])) for r in csv.DictReader(f)]
    body, sep, rest = block.partition('[[comparison]]')
    extra = ''
    for fr in fracs:
        t, x, y = walk[int(fr * (len(walk) - 1))]
        extra += f'\n[[epoch.control]]\npoint = [{x:.3f}, {y:.3f}]\ntime = {t:.6f}\naccuracy_m = 0.5\n'
    text += '[[epoch]]' + body.rstrip() + '\n' + extra + '\n' + (sep + rest if sep else '')
open(os.path.join(out, 'catalogue.toml'), 'w').write(text)
# score.py reads the truth from the case folder it is given
for name in ('truth.json', 'truth'):
    link = os.path.join(out, name)
    if not os.path.lexists(link):
        os.symlink(os.path.join(case, name), link)
