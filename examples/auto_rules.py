#!/usr/bin/env python3
"""Alternative `auto` rules scored offline on the estimate table's output
(docs/results/2026-12-18-auto-choice.md):

    cargo run --release --example estimate_table -- --validation 64 > table.md
    python3 examples/auto_rules.py table.md

Per cell the table gives, for linear, natural and cubic-local, the
estimate, the truth and both parts over the truth. Each rule picks an
interpolation per cell; printed: cells within 0.3 dB of the truly best (of
all), the worst loss, and the misses. Also the median ratio natural /
cubic-local of each part over the true ratio (its bias between the two).
Last, per material: auto against cubic-local (dB of RMSE over the
unmeasured pairs, negative where auto is lower), mean, best and worst of
its cells, the measure behind `auto` as the default
(docs/results/2026-12-18-auto-default.md).
"""
import math
import re
import statistics
import sys

CELL = re.compile(r"([\d.]+) / ([\d.]+) \(([\d.]+)×; cv ([\d.]+)×, validation ([\d.]+)×\)")
NAMES = ["linear", "natural", "cubic-local"]
PLACED = ("hybrid", "adaptive")


def rows(path):
    for line in open(path, encoding="utf-8"):
        p = [x.strip() for x in line.strip().strip("|").split("|")]
        if len(p) < 8 or p[0] == "material" or p[0].startswith("---"):
            continue
        cells = []
        for c in p[3:6]:
            m = CELL.match(c)
            if not m:
                break
            est, tr, _, cv, val = map(float, m.groups())
            cells.append({"est": est, "tr": tr, "cv": cv * tr, "val": val * tr})
        if len(cells) == 3:
            # The table's own columns: auto's loss, the lowest estimate's
            # loss, auto against cubic-local (dB).
            cells.append({"auto": float(p[7]), "lowest": float(p[8]), "vs_cubic": float(p[9])})
            yield p[0], p[1], int(p[2]), cells


def lowest(c, key="est"):
    return min(range(3), key=lambda i: c[i][key])


def score(name, table, rule):
    ok, worst, miss = 0, 0.0, []
    for mat, plan, pairs, c in table:
        k = rule(plan, c[:3])
        loss = 20 * math.log10(c[k]["tr"] / min(x["tr"] for x in c[:3]))
        ok += loss <= 0.3
        worst = max(worst, loss)
        if loss > 0.3:
            miss.append(f"{mat} {plan} @ {pairs}: {NAMES[k]} {loss:.2f} dB")
    print(f"{name}: {ok} of {len(table)} within 0.3 dB, worst {worst:.2f} dB")
    for m in miss:
        print("    " + m)


def main():
    table = list(rows(sys.argv[1]))
    mean = lambda key: statistics.mean(c[3][key] for _, _, _, c in table)
    print(f"the table's columns, means over {len(table)} cells: auto's loss {mean('auto'):.3f} dB, "
          f"the lowest estimate's loss {mean('lowest'):.3f} dB, auto against cubic-local {mean('vs_cubic'):+.3f} dB")
    score("lowest estimate", table, lambda plan, c: lowest(c))
    for a in (0.6, 0.67, 0.8, 1.0):
        score(
            f"lowest validation^{a} * cv^{1 - a:.2f}",
            table,
            lambda plan, c, a=a: min(
                range(3), key=lambda i: a * math.log(c[i]["val"]) + (1 - a) * math.log(c[i]["cv"])
            ),
        )
    for m in (1.02, 1.04, 1.08, 1.1):
        score(
            f"cubic-local on placed plans unless another's estimate is {100 * (m - 1):.0f} % lower",
            table,
            lambda plan, c, m=m: 2
            if plan in PLACED and c[2]["est"] <= m * c[lowest(c)]["est"]
            else lowest(c),
        )
    bias = lambda key: statistics.median(
        (c[1][key] / c[2][key]) / (c[1]["tr"] / c[2]["tr"]) for _, _, _, c in table
    )
    print(f"median (natural / cubic-local) over the true ratio: cross-validation {bias('cv'):.3f}, "
          f"validation {bias('val'):.3f}")
    print("per material, auto against cubic-local (dB; negative: auto lower): cells, mean, best, worst")
    materials = {}
    for mat, _, _, c in table:
        materials.setdefault(mat, []).append(c[3]["vs_cubic"])
    for mat, v in materials.items():
        print(f"    {mat}: {len(v)}, {statistics.mean(v):+.2f}, {min(v):+.2f}, {max(v):+.2f}")


if __name__ == "__main__":
    main()
