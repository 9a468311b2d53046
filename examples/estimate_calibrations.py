"""Calibration variants of the error estimate, scored on estimate_study's output.

    cargo run --release --example estimate_study > study.jsonl    # about 12 min
    .venv/bin/python examples/estimate_calibrations.py study.jsonl [-v]

For every (material, plan, pairs, interpolation) line: the estimate of each
variant over the truth (within 0.67-1.5x counts), and per plan whether the
lowest estimate picks an interpolation within 0.3 dB of the truly best.
`base` is planner::estimate's range calibration; the rest were tried
(docs/results/2026-12-15-error-estimate.md, 2026-12-17 section). With -v,
every cell outside the bounds.
"""
import json, sys, math, collections
import numpy as np

rows = [json.loads(l) for l in open(sys.argv[1])] if __name__ == '__main__' else []


def base(r, **_):
    e = np.array(r["held_error"]); w = np.array(r["held_weight"]); wu = np.array(r["unmeasured_weight"])
    return math.sqrt(e.sum() / w.sum() * wu.mean())


def strat(r, bins=6, **_):
    e = np.array(r["held_error"]); w = np.array(r["held_weight"]); wu = np.array(r["unmeasured_weight"])
    lw = np.log(np.maximum(w, 1e-30)); lu = np.log(np.maximum(wu, 1e-30))
    edges = np.quantile(lw, np.linspace(0, 1, bins + 1))[1:-1]
    bj = np.searchsorted(edges, lw); bu = np.searchsorted(edges, lu)
    q = np.array([e[bj == b].sum() / max(w[bj == b].sum(), 1e-300) for b in range(bins)])
    return math.sqrt((q[bu] * wu).mean())


def kern(r, bw=1.0, **_):
    e = np.array(r["held_error"]); w = np.array(r["held_weight"]); wu = np.array(r["unmeasured_weight"])
    lw = np.log(np.maximum(w, 1e-30)); lu = np.log(np.maximum(wu, 1e-30))
    # evaluate on a grid of lu quantiles for speed
    grid = np.linspace(lu.min(), lu.max(), 64)
    K = np.exp(-0.5 * ((grid[:, None] - lw[None, :]) / bw) ** 2)
    qg = (K @ e) / np.maximum(K @ w, 1e-300)
    q = np.interp(lu, grid, qg)
    return math.sqrt((q * wu).mean())


def geo(r, p=1.0, **_):
    e = np.array(r["held_error"]); w = np.array(r["held_weight"]) * np.array(r["held_spread"]) ** p
    wu = np.array(r["unmeasured_weight"]) * np.array(r["unmeasured_spread"]) ** p
    return math.sqrt(e.sum() / w.sum() * wu.mean())


def geostrat(r, p=1.0, bins=6, **_):
    r2 = dict(r)
    r2["held_weight"] = list(np.array(r["held_weight"]) * np.array(r["held_spread"]) ** p)
    r2["unmeasured_weight"] = list(np.array(r["unmeasured_weight"]) * np.array(r["unmeasured_spread"]) ** p)
    return strat(r2, bins=bins)


def evaluate(name, fn, **kw):
    ratios = []
    groups = collections.defaultdict(list)
    for r in rows:
        t = math.sqrt(np.mean(r["true_se"]))
        est = fn(r, **kw)
        ratios.append((est / t, r["material"], r["plan"], r["pairs"], r["interpolation"]))
        groups[(r["material"], r["plan"], r["pairs"])].append((est, t, r["interpolation"]))
    inside = sum(0.67 <= x[0] <= 1.5 for x in ratios)
    losses = []
    for k, g in groups.items():
        pick = min(g, key=lambda x: x[0]); best = min(g, key=lambda x: x[1])
        losses.append((20 * math.log10(pick[1] / best[1]), k, pick[2], best[2]))
    ok = sum(l[0] <= 0.3 for l in losses)
    lo = min(ratios); hi = max(ratios); wl = max(losses)
    print(f"{name:28s} within: {inside}/{len(ratios)}  range {lo[0]:.2f}-{hi[0]:.2f}  pick ok {ok}/{len(losses)} worst {wl[0]:.2f} mean loss {np.mean([l[0] for l in losses]):.3f}")
    if "-v" in sys.argv:
        for x in sorted(ratios):
            if not 0.67 <= x[0] <= 1.5:
                print("   ", f"{x[0]:.2f}", *x[1:])
        for l in sorted(losses, reverse=True)[:8]:
            if l[0] > 0.3:
                print("   loss", f"{l[0]:.2f}", *l[1:])




def ustrat(r, qs=(0.25, 0.5, 0.75, 0.9), **_):
    e = np.array(r["held_error"]); w = np.array(r["held_weight"]); wu = np.array(r["unmeasured_weight"])
    lw = np.log(np.maximum(w, 1e-30)); lu = np.log(np.maximum(wu, 1e-30))
    edges = np.quantile(lu, qs)
    bj = np.searchsorted(edges, lw); bu = np.searchsorted(edges, lu)
    tot = 0.0
    for b in range(len(qs) + 1):
        if not np.any(bu == b):
            continue
        m = bj == b
        if m.sum() < 5:  # too few held-out pairs: fall back to the global ratio
            q = e.sum() / w.sum()
        else:
            q = e[m].sum() / max(w[m].sum(), 1e-300)
        tot += q * wu[bu == b].sum()
    return math.sqrt(tot / len(wu))


def ustrat_mean(r, **kw):
    # the same, but per-bin mean error (not range-calibrated inside the bin)
    e = np.array(r["held_error"]); w = np.array(r["held_weight"]); wu = np.array(r["unmeasured_weight"])
    lw = np.log(np.maximum(w, 1e-30)); lu = np.log(np.maximum(wu, 1e-30))
    qs = (0.25, 0.5, 0.75, 0.9)
    edges = np.quantile(lu, qs)
    bj = np.searchsorted(edges, lw); bu = np.searchsorted(edges, lu)
    tot = 0.0
    for b in range(len(qs) + 1):
        m = bj == b
        if not np.any(bu == b):
            continue
        em = e[m].mean() if m.sum() >= 5 else e.mean()
        tot += em * (bu == b).sum()
    return math.sqrt(tot / len(wu))



if __name__ == '__main__':
    evaluate("base", base)
    for b in (3, 4, 6, 8, 12):
        evaluate(f"strat bins={b}", strat, bins=b)
    for bw in (0.5, 1.0, 2.0):
        evaluate(f"kernel bw={bw}", kern, bw=bw)
    for p in (0.5, 1.0, 2.0):
        evaluate(f"geo p={p}", geo, p=p)
    for p in (1.0, 2.0):
        evaluate(f"geostrat p={p}", geostrat, p=p)
    print("--- unmeasured-quantile strata")
    evaluate("ustrat 4", ustrat)
    evaluate("ustrat 2", ustrat, qs=(0.5,))
    evaluate("ustrat 8", ustrat, qs=(0.1, 0.25, 0.4, 0.5, 0.6, 0.75, 0.9))
    evaluate("ustrat_mean", ustrat_mean)
