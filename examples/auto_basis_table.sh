#!/usr/bin/env bash
# `reconstruct --interpolation auto` with and without the basis candidates
# (docs/results/2026-12-16-basis.md): per material and plan, the true
# per-pixel RMSE of the unmeasured pairs and what auto chose, for
# --auto-basis never (interpolations only) and the default
# (material-plans: the basis is offered on basis, hybrid, adaptive and paper
# plans, and chosen only at ≤ 0.8× the best interpolation's estimate).
# Usage: examples/auto_basis_table.sh [data dir]; about 25 min on 2 cores
# (AUTO_TABLE_SHARED_ONLY=1: the shared materials only).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
data="${1:-$here/../shared/data}"
cargo build --release --quiet --manifest-path "$here/Cargo.toml"
btf="$here/target/release/btf"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
r() { # archive plan mode → "RMSE (choice)"
  local out
  out="$("$btf" reconstruct --no-estimate --input "$1" --plan "$2" --interpolation auto --auto-basis "$3" \
        --reference "$1" --output "$work/rec" 2>/dev/null)"
  echo "$(sed -n 's/.*unmeasured pairs \([0-9][0-9.]*\).*/\1/p' <<<"$out" | head -1) ($(sed -n 's/^auto: \([^ ]*\).*/\1/p' <<<"$out"))"
}
# shellcheck source=examples/basis_materials.sh
source "$here/examples/basis_materials.sh"
basis_materials "$btf" "$work" "${AUTO_TABLE_SHARED_ONLY:-0}"
echo "| material | plan | pairs | auto, interpolations only | auto, default |"
echo "|---|---|---|---|---|"
for m in "${materials[@]}"; do
  case "$m" in /*) a="$m"; m="$(basename "$m")";; *) a="$data/$m";; esac
  for n in 328 788 1312; do
    "$btf" plan --input "$a" --samples "$n" -o "$work/p.json" >/dev/null 2>&1
    echo "| $m | hybrid | $n | $(r "$a" "$work/p.json" never) | $(r "$a" "$work/p.json" material-plans) |"
  done
  "$btf" plan --strategy adaptive --input "$a" --samples 788 -o "$work/p.json" >/dev/null 2>&1
  echo "| $m | adaptive | 788 | $(r "$a" "$work/p.json" never) | $(r "$a" "$work/p.json" material-plans) |"
  "$btf" plan --strategy uniform --samples 328 -o "$work/p.json" >/dev/null 2>&1
  echo "| $m | uniform | 328 | $(r "$a" "$work/p.json" never) | $(r "$a" "$work/p.json" always) (always) |"
done
