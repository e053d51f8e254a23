#!/usr/bin/env bash
# Makes the PCD fixtures of tests/pcd_fixtures.rs with PCL itself (Debian's
# pcl-tools), from one hand-written ASCII source cloud. Run once; the outputs
# are committed so the tests need no PCL.
#   apt-get install pcl-tools && bash tests/data/pcd/make_fixtures.sh
set -euo pipefail
cd "$(dirname "$0")"
python3 - <<'PY'
import struct
# 12 points: every PCD type, COUNT > 1, a '_' padding field, packed rgb, float64 time.
lines = []
for i in range(12):
    x = 452000.25 + i * 1.5          # float32 rounds this: compared as float32
    y = -3.125 * i
    z = 1600.0 + 0.5 * i
    intensity = float(i * 10)
    r, g, b = (i * 20) % 256, 255 - i * 7, 17 * (i % 15)
    bits = (r << 16) | (g << 8) | b
    # PCL reads an F rgb token as a float and writes rgb back as TYPE U, its bits
    rgb = repr(struct.unpack('<f', struct.pack('<I', bits))[0])
    normal = (0.1 * i, -0.2 * i, 1.0)
    ring = i % 16                      # U2
    label = 200 + i                    # U1
    offset = -1000 + i * 250           # I4
    big = 2**40 + i                    # I8
    small = -5 + i                     # I1
    word = -30000 + i                  # I2
    bigu = 2**33 + i                   # U8
    time = 1676012345.123456 + i * 0.1 # F8, microseconds must survive
    pad = 0
    lines.append(f"{x!r} {y!r} {z!r} {intensity} {rgb} {normal[0]:.6f} {normal[1]:.6f} {normal[2]:.6f} "
                 f"{pad} {ring} {label} {offset} {big} {small} {word} {bigu} {time:.6f}")
hdr = """# .PCD v0.7 - Point Cloud Data file format
VERSION 0.7
FIELDS x y z intensity rgb normal _ ring label offset big small word bigu time
SIZE 4 4 4 4 4 4 4 2 1 4 8 1 2 8 8
TYPE F F F F F F F U U I I I I U F
COUNT 1 1 1 1 1 3 1 1 1 1 1 1 1 1 1
WIDTH 12
HEIGHT 1
VIEWPOINT 0 0 0 1 0 0 0
POINTS 12
DATA ascii
"""
open("source_ascii.pcd", "w").write(hdr + "\n".join(lines) + "\n")

# LIO-SAM's transformations.pcd layout: x y z intensity roll pitch yaw (F4) time (F8), 36 bytes.
rows = []
for i in range(20):
    t = 1676012345.0 + i * 1.000001 + 0.000007
    rows.append(f"{i*0.75!r} {-0.5*i!r} {0.25*i!r} {float(i)} 0.01 -0.02 {0.1*i:.6f} {t:.6f}")
hdr = f"""# .PCD v0.7 - Point Cloud Data file format
VERSION 0.7
FIELDS x y z intensity roll pitch yaw time
SIZE 4 4 4 4 4 4 4 8
TYPE F F F F F F F F
COUNT 1 1 1 1 1 1 1 1
WIDTH 20
HEIGHT 1
VIEWPOINT 0 0 0 1 0 0 0
POINTS 20
DATA ascii
"""
open("lio_source_ascii.pcd", "w").write(hdr + "\n".join(rows) + "\n")
PY
pcl_convert_pcd_ascii_binary source_ascii.pcd pcl_ascii.pcd 0 12
pcl_convert_pcd_ascii_binary source_ascii.pcd pcl_binary.pcd 1
pcl_convert_pcd_ascii_binary source_ascii.pcd pcl_binary_compressed.pcd 2
pcl_convert_pcd_ascii_binary lio_source_ascii.pcd lio_transformations.pcd 1
rm lio_source_ascii.pcd
