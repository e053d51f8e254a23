"""Rasters for the bench scripts, read through gdal_translate's ASCII grid (no
Python GDAL needed)."""
import os, subprocess, tempfile

import numpy as np


def read_grid(path):
    """(values with NaN for nodata, x of the left edge, y of the top edge, cell)."""
    with tempfile.TemporaryDirectory() as d:
        asc = os.path.join(d, 'g.asc')
        if path.endswith('.asc'):
            asc = path
        else:
            subprocess.run(['gdal_translate', '-q', '-of', 'AAIGrid', path, asc], check=True)
        h = {}
        with open(asc) as f:
            for _ in range(6):
                k, v = f.readline().split()
                h[k.lower()] = float(v)
        a = np.loadtxt(asc, skiprows=6)
    a[a == h['nodata_value']] = np.nan
    cell = h['cellsize']
    return a, h['xllcorner'], h['yllcorner'] + a.shape[0] * cell, cell
