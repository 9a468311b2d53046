"""Independent reference for the Rust Clough-Tocher interpolation: scipy.

Input: a JSON case written by tests/scipy_clough_tocher.rs with sample
points, values (n x k), query points, and the Rust results. Output (stdout):
one JSON object of measured differences; the Rust test asserts the bounds.

* triangulation: do scipy (Qhull) and spade produce the same triangles?
* global: scipy's own estimator run to convergence (tol 1e-13) vs the Rust
  exact solve: gradients and interpolated values;
* element: scipy's element evaluated with the Rust local gradients injected
  (ip.grad) vs the Rust local-gradient operator, i.e. the element alone;
* local_vs_global: how far the local estimator is from scipy's.
"""
import json
import sys

import numpy as np
from scipy.interpolate import CloughTocher2DInterpolator
from scipy.spatial import Delaunay


def main(path):
    case = json.load(open(path))
    pts = np.array(case["points"], dtype=float)
    vals = np.array(case["values"], dtype=float)
    q = np.array(case["queries"], dtype=float)
    rng = float(vals.max() - vals.min())

    tri = Delaunay(pts)
    ours = {tuple(sorted(t)) for t in case["triangles"]}
    theirs = {tuple(sorted(int(i) for i in t)) for t in tri.simplices}

    ip = CloughTocher2DInterpolator(tri, vals, tol=1e-13, maxiter=200000)
    ref = ip(q)
    inside = np.all(np.isfinite(ref), axis=1)
    g_ref = ip.grad  # (n, k, 2)
    g_rust = np.array(case["global_gradients"], dtype=float)
    rust_global = np.array(case["rust_global"], dtype=float)
    rust_local = np.array(case["rust_local"], dtype=float)

    ip_local = CloughTocher2DInterpolator(tri, vals)
    ip_local.grad = np.ascontiguousarray(np.array(case["local_gradients"], dtype=float))
    ref_local = ip_local(q)

    out = {
        "n_points": int(len(pts)),
        "n_queries_inside": int(inside.sum()),
        "value_range": rng,
        "same_triangulation": ours == theirs,
        "triangles_only_rust": len(ours - theirs),
        "global_gradient_max_abs": float(np.max(np.abs(g_ref - g_rust))),
        "global_gradient_scale": float(np.max(np.abs(g_ref))),
        "global_value_max_abs": float(np.max(np.abs(ref[inside] - rust_global[inside]))),
        "element_value_max_abs": float(np.max(np.abs(ref_local[inside] - rust_local[inside]))),
        "local_vs_global_max_abs": float(np.max(np.abs(ref[inside] - rust_local[inside]))),
        "local_vs_global_rms": float(np.sqrt(np.mean((ref[inside] - rust_local[inside]) ** 2))),
    }
    if "truth" in case:
        truth = np.array(case["truth"], dtype=float)
        out["scipy_rmse_vs_truth"] = float(np.sqrt(np.mean((ref[inside] - truth[inside]) ** 2)))
        out["local_rmse_vs_truth"] = float(np.sqrt(np.mean((rust_local[inside] - truth[inside]) ** 2)))
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1])
