"""The change in true unmeasured-pair RMSE between two estimate_table runs
(docs/results/2026-12-17-validation-pairs.md, "What it costs"), per plan:
mean and worst dB of B against A over the cells both hold (positive: B worse).

    cargo run --release --example estimate_table > a.md
    cargo run --release --example estimate_table -- --validation 64 --validation-within > b.md
    python3 examples/estimate_table_diff.py a.md b.md
"""
import collections, math, re, sys


def truths(path):
    out = {}
    for line in open(path):
        c = [x.strip() for x in line.split("|")[1:-1]]
        if len(c) < 8 or c[0] in ("material", "") or c[0].startswith("---"):
            continue
        for i, name in zip((3, 4, 5), ("linear", "natural", "cubic-local")):
            m = re.search(r"[\d.]+ / ([\d.]+) \(", c[i])
            if m:
                out[(c[0], c[1], c[2], name)] = float(m.group(1))
    return out


a, b = truths(sys.argv[1]), truths(sys.argv[2])
per = collections.defaultdict(list)
for k in a.keys() & b.keys():
    per[k[1]].append((20 * math.log10(b[k] / a[k]), k))
for plan, d in sorted(per.items()):
    worst = max(d)
    print(f"{plan:9s} mean {sum(x for x, _ in d) / len(d):+.2f} dB, worst {worst[0]:+.2f} dB ({' '.join(worst[1])}), {len(d)} cells")
