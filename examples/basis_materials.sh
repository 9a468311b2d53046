# Sourced by basis_table.sh and auto_basis_table.sh: the materials the basis
# is scored on. `basis_materials <btf> <work dir> <shared only>` sets the
# array `materials`: the shared sets (names under the data folder), then,
# unless <shared only> is 1, a dozen procedural materials outside the
# built-in library (seeds 1–12; the library uses 101–112), 24 px, written
# into <work dir> (absolute paths).
basis_materials() {
  local btf=$1 work=$2 shared_only=$3 spec name
  materials=(glazed-tile-32.ubo2003.zip glazed-tile-32.exr.zip leather-dark-32.ubo2003.zip weave-gold-32.ubo2003.zip
    weave-gold-16.exr.zip)
  [ "$shared_only" = 1 ] && return 0
  local synth=(
    "default --seed 1" "sharp --seed 2" "broad --seed 3" "anisotropic --seed 4" "diffuse --seed 5"
    "default --seed 6 --roughness 0.06" "sharp --seed 7 --roughness 0.08" "anisotropic --seed 8 --anisotropy 3"
    "diffuse --seed 9 --relief 0.15" "default --seed 10 --relief 0.2" "broad --seed 11 --relief 0.02"
    "sharp --seed 12 --relief 0.1"
  )
  for spec in "${synth[@]}"; do
    name="synth-$(tr ' ' '_' <<<"${spec//--/}").exr.zip"
    # shellcheck disable=SC2086
    "$btf" synth --size 24 --material $spec -o "$work/$name" >/dev/null
    materials+=("$work/$name")
  done
}
