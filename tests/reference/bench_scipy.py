"""scipy reference timing for `btf bench` (embedded in the binary).

Reads raw little-endian float64 arrays written by `btf bench`:
points (n x 2), values (n x k), queries (q x 2); times scipy's
CloughTocher2DInterpolator with default settings (tol 1e-6, maxiter 400),
triangulating once (scipy.spatial.Delaunay) and interpolating all k value
columns at once; writes the interpolated values (q x k) and prints JSON.
"""
import json
import sys
import time

import numpy as np
from scipy.interpolate import CloughTocher2DInterpolator
from scipy.spatial import Delaunay


def main(meta_path):
    meta = json.load(open(meta_path))
    n, k, q = meta["n_samples"], meta["k"], meta["n_queries"]
    pts = np.fromfile(meta["points"], dtype="<f8").reshape(n, 2)
    vals = np.fromfile(meta["values"], dtype="<f8").reshape(n, k)
    qs = np.fromfile(meta["queries"], dtype="<f8").reshape(q, 2)
    t0 = time.perf_counter()
    tri = Delaunay(pts)
    t1 = time.perf_counter()
    best = None
    for _ in range(meta.get("repeats", 1)):
        t2 = time.perf_counter()
        out = CloughTocher2DInterpolator(tri, vals)(qs)
        t3 = time.perf_counter()
        best = t3 - t2 if best is None else min(best, t3 - t2)
    out.astype("<f8").tofile(meta["output"])
    print(json.dumps({"triangulate_s": t1 - t0, "interpolate_s": best, "scipy": __import__("scipy").__version__}))


if __name__ == "__main__":
    main(sys.argv[1])
