#!/usr/bin/env bash
# The UBO2014-sized run of issue 15 (docs/results/2026-12-17-ubo2014-scale.md):
# a 151-direction layout (22801 pairs) at SIZE² px (default 400), through
# plan, the single-process reconstruction, the cluster (--workers 2) and the
# export, with --compression none, each step's time and peak RSS beside the
# time this disk takes to write and fsync the same bytes.
#
# Rendering all 22801 images at 400² would take about an hour here, so the
# input is what a lab's rig leaves: the plan is made from a 32 px render of
# the same material (plan --input decodes only its slices), then only the
# planned pairs are rendered at SIZE² (`synth --only-plan`). Outputs are
# compared by digest and deleted as soon as they are measured (one 400²
# output is 22 GB). The single process needs about twice the output on
# disk (its half spill and the output); the --workers step about 3.3× (the
# store's samples and tiles, the export's spill and the output: 73 GB at
# 400²), and it is skipped, saying so, when the disk has less free.
#
#     cargo build --release && tests/bench/ubo2014_scale.sh [SIZE] [WORK]
set -Eeuo pipefail
trap 'rc=$?; echo "ubo2014_scale.sh: line $LINENO: \"$BASH_COMMAND\" failed with status $rc" >&2' ERR
size=${1:-400}
work=${2:-target/bench-ubo2014-$size}
btf=$(realpath "${BTF_BIN:-target/release/btf}")
rings="0:1,15:10,30:20,45:30,60:40,75:50"
mkdir -p "$work" && cd "$work"
rm -rf in out.zip store
row() { printf '| %s | %s | %s | %s | %s |\n' "$@"; }
# Runs a step under /usr/bin/time: seconds and peak RSS (MiB) to $secs/$rss.
timed() {
    local name=$1
    shift
    /usr/bin/time -f "%e %M" -o time.txt "$@" >"$name.log" 2>&1 || { cat "$name.log" >&2; return 1; }
    read -r secs kb <time.txt
    rss=$((kb / 1024))
}
size_of() { du -sb "$1" | cut -f1; }
digest() { find "$1" -type f -print0 | sort -z | xargs -0 cat | sha256sum | cut -c1-16; }

"$btf" synth --size 32 --rings "$rings" -o s32.zip >/dev/null
timed plan "$btf" plan --input s32.zip -o plan.json
pairs=$(python3 -c 'import json,sys; print(len(json.load(open("plan.json"))["pairs"]))')
echo "| step | seconds | output GB | peak RSS MiB | × disk |"
echo "|---|---|---|---|---|"
row "plan --input (32 px render, 22801 pairs)" "$secs" "-" "$rss" "-"
timed synth "$btf" synth --size "$size" --rings "$rings" --only-plan plan.json --form exr-folder -o in
row "synth --only-plan ($pairs planned pairs at ${size}²)" "$secs" "$(python3 -c "print(f'{$(size_of in)/1e9:.2f}')")" "$rss" "-"

# The single process first: its output size is what the disk is timed on.
timed single "$btf" reconstruct -i in -p plan.json -o out.zip --no-estimate --interpolation cubic-local --compression none
single_s=$secs single_rss=$rss
bytes=$(size_of out.zip)
single_digest=$(digest out.zip)
rm -f out.zip
# The disk: the same bytes written and fsynced.
dd_start=$(date +%s.%N)
dd if=/dev/zero of=dd.bin bs=16M count=$((bytes / 16777216 + 1)) conv=fdatasync status=none
dd_s=$(python3 -c "print(f'{$(date +%s.%N) - $dd_start:.2f}')")
rm -f dd.bin
ratio() { python3 -c "print(f'{$1 / $dd_s:.2f}')"; }
gb=$(python3 -c "print(f'{$bytes/1e9:.2f}')")
row "reconstruct, one process" "$single_s" "$gb" "$single_rss" "$(ratio "$single_s")"

need=$((bytes * 33 / 10))
free=$(($(df -B1 --output=avail . | tail -1)))
if [ "$free" -lt "$need" ]; then
    row "reconstruct --workers 2: skipped, needs $((need / 1000000000)) GB of disk, $((free / 1000000000)) GB free" "-" "-" "-" "-"
    row "dd of the same bytes (fdatasync)" "$dd_s" "$gb" "-" "1.00"
    exit 0
fi
timed workers "$btf" reconstruct -i in -p plan.json -o out.zip --no-estimate --interpolation cubic-local --compression none \
    --workers 2 --store store --tile-compression none
row "reconstruct --workers 2 (tiles, store, export)" "$secs" "$gb" "$rss" "$(ratio "$secs")"
workers_digest=$(digest out.zip)
rm -f out.zip
timed export "$btf" export --from store --output out.zip --compression none
row "export alone (from the workers' store)" "$secs" "$gb" "$rss" "$(ratio "$secs")"
export_digest=$(digest out.zip)
rm -rf out.zip store
row "dd of the same bytes (fdatasync)" "$dd_s" "$gb" "-" "1.00"
echo
echo "output digests (sha256 of the archive): one process $single_digest, workers $workers_digest, export $export_digest"
[ "$single_digest" = "$workers_digest" ] && [ "$single_digest" = "$export_digest" ] || {
    echo "the outputs differ" >&2
    exit 1
}
echo "the three outputs are byte-identical"
