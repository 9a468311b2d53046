"""How a draw of validation pairs would estimate the unmeasured pairs' error,
simulated on estimate_study's output (docs/results/2026-12-17-validation-pairs.md).

    cargo run --release --example estimate_study -- --quick > study.jsonl
    .venv/bin/python examples/validation_draws.py study.jsonl [K]
    .venv/bin/python examples/validation_draws.py study.jsonl --concentration

For every (material, plan, interpolation) line, K pairs are drawn 100 times
from the plan's unmeasured pairs and their true squared errors (the study's
`true_se`) stand for what the validation pairs would measure. Draw schemes:
`hu-order` (K equal runs of the unmeasured pairs in HU order, one pair from
each), and strata of the half-vector angle θh with a share of K each
(planner::validation's is `θh 8/20 .25/.25/.5`); the stratified mean weights
each stratum by its share of the unmeasured pairs. `geo-mean` combines the
draw with the line's range-calibrated cross-validation estimate.
`--concentration` prints instead the layout's share of pairs per stratum and,
per cubic-local line, the share of the squared error held by the top 1 % of
the unmeasured pairs and by the exact mirror pairs (θh < 1°). Prints, per
scheme, how many of the lines are expected within 0.67-1.5x of the truth
(the mean over draws) and the lines most often outside.
"""
import collections, json, math, sys

import numpy as np

RINGS = [(0, 1), (15, 6), (30, 12), (45, 18), (60, 20), (75, 24)]  # UBO2003


def half_angles():
    dirs = []
    for th, n in RINGS:
        for k in range(n):
            t, p = math.radians(th), math.radians(360 * k / n)
            dirs.append((math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), math.cos(t)))
    d = np.array(dirs)
    n = len(d)
    h = np.repeat(d, n, axis=0) + np.tile(d, (n, 1))
    h /= np.linalg.norm(h, axis=1)[:, None]
    return np.degrees(np.arccos(np.clip(h[:, 2], -1, 1)))


def concentration(rows, theta_h):
    edges = [8, 20]
    shares = np.bincount(np.searchsorted(edges, theta_h, side="right"), minlength=3) / len(theta_h)
    print("pairs per stratum (<8°, 8-20°, >=20°):", np.round(100 * shares, 1), "%")
    for r in rows:
        if r["interpolation"] != "cubic-local":
            continue
        u, se = np.array(r["unmeasured"]), np.array(r["true_se"])
        top = np.sort(se)[::-1]
        print(f"{r['material']:28s} {r['plan']:8s} top 1 % of pairs: {top[: max(1, len(top) // 100)].sum() / se.sum():.2f}"
              f"  mirror pairs (θh < 1°): {se[theta_h[u] < 1].sum() / se.sum():.2f}")


def main():
    rows = [json.loads(l) for l in open(sys.argv[1])]
    theta_h = half_angles()
    if "--concentration" in sys.argv:
        return concentration(rows, theta_h)
    k = int(sys.argv[2]) if len(sys.argv) > 2 else 64
    rng = np.random.default_rng(0)
    schemes = {
        "θh 5/15 1/3 each": ([5, 15], [1 / 3, 1 / 3, 1 / 3]),
        "θh 1/8/20 1/4 each": ([1, 8, 20], [0.25] * 4),
        "θh 8/20 .25/.25/.5": ([8, 20], [0.25, 0.25, 0.5]),
    }

    def hu_order(u):
        return np.array([rng.integers(s * len(u) // k, max((s + 1) * len(u) // k, s * len(u) // k + 1)) for s in range(k)])

    def stratified(u, edges, shares):
        s = np.searchsorted(edges, theta_h[u], side="right")
        idx, w = [], []
        for b, a in enumerate(shares):
            pool = np.nonzero(s == b)[0]
            m = min(int(round(a * k)), len(pool))
            for j in range(m):
                lo, hi = j * len(pool) // m, (j + 1) * len(pool) // m
                idx.append(pool[rng.integers(lo, max(hi, lo + 1))])
                w.append(len(pool) / m)
        return np.array(idx), np.array(w)

    res = collections.defaultdict(list)
    for r in rows:
        u = np.array(r["unmeasured"])
        se = np.array(r["true_se"])
        truth = math.sqrt(se.mean())
        e, w, wu = (np.array(r[x]) for x in ("held_error", "held_weight", "unmeasured_weight"))
        cv = math.sqrt(e.sum() / w.sum() * wu.mean()) / truth
        key = (r["material"], r["plan"], r["interpolation"])
        for _ in range(100):
            res[("cross-validation",) + key].append(cv)
            res[("hu-order",) + key].append(math.sqrt(se[hu_order(u)].mean()) / truth)
            for name, (edges, shares) in schemes.items():
                i, wt = stratified(u, edges, shares)
                est = math.sqrt((se[i] * wt).sum() / wt.sum()) / truth
                res[(name,) + key].append(est)
                res[("geo-mean " + name,) + key].append(math.sqrt(est * cv))
    summary = collections.defaultdict(list)
    for key, v in res.items():
        v = np.array(v)
        summary[key[0]].append((np.mean((v >= 0.67) & (v <= 1.5)), np.median(v), key[1:]))
    for name, cells in summary.items():
        within = sum(c[0] for c in cells)
        worst = sorted(cells, key=lambda c: c[0])[:3]
        print(f"{name:30s} K={k}: expected within {within:.1f}/{len(cells)}; medians {min(c[1] for c in cells):.2f}-{max(c[1] for c in cells):.2f}; "
              + "; ".join(f"{c[0]:.2f} {' '.join(c[2])}" for c in worst))


if __name__ == "__main__":
    main()
