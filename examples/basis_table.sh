#!/usr/bin/env bash
# The learned-basis table of docs/results/2026-12-16-basis.md: per shared
# material and budget (5/12/20 % of the 6561 pairs), the true per-pixel RMSE
# of the unmeasured pairs for the basis plan reconstructed with basis,
# basis+residual, linear and auto, the basis plan with the slices' priors
# (basis, auto), a lattice of the same size (linear,
# natural), and the hybrid plan with natural neighbours.
# Usage: examples/basis_table.sh [data dir] (default ../shared/data); about 20 min
# (BASIS_TABLE_SHARED_ONLY=1: the shared materials only, about 6 min).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
data="${1:-$here/../shared/data}"
cargo build --release --quiet --manifest-path "$here/Cargo.toml"
btf="$here/target/release/btf"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
rmse() { # archive plan interpolation → "unmeasured RMSE" (and the auto choice)
  local out
  out="$("$btf" reconstruct --no-estimate --input "$1" --plan "$2" --interpolation "$3" --reference "$1" \
        --output "$work/rec" 2>/dev/null)"
  local r
  r="$(sed -n 's/.*unmeasured pairs \([0-9][0-9.]*\).*/\1/p' <<<"$out" | head -1)"
  if [ "$3" = auto ]; then
    echo "$r ($(sed -n 's/^auto: \([^ ]*\).*/\1/p' <<<"$out"))"
  else
    echo "$r"
  fi
}
echo "| material | pairs | basis plan: basis | basis+residual | linear | auto (choice) | with slices: basis | auto (choice) | lattice: linear | lattice: natural | hybrid: natural |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
# shellcheck source=examples/basis_materials.sh
source "$here/examples/basis_materials.sh"
basis_materials "$btf" "$work" "${BASIS_TABLE_SHARED_ONLY:-0}"
for m in "${materials[@]}"; do
  case "$m" in /*) a="$m"; m="$(basename "$m")";; *) a="$data/$m";; esac
  counts="328 788 1312"
  case "$m" in synth-*) counts="328 1312";; esac
  for n in $counts; do
    "$btf" plan --strategy basis --samples "$n" -o "$work/b.json" >/dev/null
    "$btf" plan --strategy basis --input "$a" --basis-prior-share 0.15 --samples "$n" -o "$work/bs.json" >/dev/null
    "$btf" plan --strategy uniform --samples "$n" -o "$work/u.json" >/dev/null
    "$btf" plan --input "$a" --samples "$n" -o "$work/h.json" >/dev/null 2>&1
    echo "| $m | $n | $(rmse "$a" "$work/b.json" basis) | $(rmse "$a" "$work/b.json" basis+residual) | $(rmse "$a" "$work/b.json" linear) | $(rmse "$a" "$work/b.json" auto) | $(rmse "$a" "$work/bs.json" basis) | $(rmse "$a" "$work/bs.json" auto) | $(rmse "$a" "$work/u.json" linear) | $(rmse "$a" "$work/u.json" natural) | $(rmse "$a" "$work/h.json" natural) |"
  done
done
