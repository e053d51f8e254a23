"""Reads a LAS/LAZ file with laspy (lazrs backend) and prints the read speed.

python3 benches/laspy_read.py FILE [REPEATS]
"""
import sys, time
import laspy

path = sys.argv[1]
repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
best = float("inf")
for _ in range(repeats):
    t = time.perf_counter()
    las = laspy.read(path)
    x, y, z = las.x, las.y, las.z  # scaled coordinates, as ascdams makes them
    best = min(best, time.perf_counter() - t)
n = len(las.points)
print(f"laspy {laspy.__version__}: {n} points in {best:.3f} s (best of {repeats}): {n / best / 1e6:.2f} M points/s")
