#!/usr/bin/env bash
# Peak RSS and wall time of reconstruct (in memory, streamed, 2 embedded
# workers) and export at a given size, beside the time to write the same
# output bytes with dd (the disk-write limit, measured in the same run).
#   tests/bench/bounded_memory.sh 128 [workdir]
# Needs GNU time (/usr/bin/time) and a release build (cargo build --release).
set -euo pipefail
size=${1:-128}
work=${2:-target/bench-memory}
btf=${BTF:-$(pwd)/target/release/btf}
mkdir -p "$work"
cd "$work"
[ -f "s$size.zip" ] || "$btf" synth --size "$size" --output "s$size.zip" >/dev/null
"$btf" plan --input "s$size.zip" -o plan.json >/dev/null
measure() { # name, then the command
  local name=$1; shift
  /usr/bin/time -f "%e %M" -o time.txt "$@" >/dev/null 2>&1
  read -r secs kb <time.txt
  printf '| %s | %s | %.2f | %.0f |\n' "$size" "$name" "$secs" "$((kb / 1024))"
}
rm -rf out-*.zip store
echo "| size | step | seconds | peak RSS MiB |"
echo "|---|---|---|---|"
measure "reconstruct, in memory (--max-memory-gib 64)" \
  "$btf" reconstruct -i "s$size.zip" -p plan.json -o out-memory.zip --no-estimate --interpolation cubic-local --max-memory-gib 64
measure "reconstruct, default (streamed above 0.5 GiB)" \
  "$btf" reconstruct -i "s$size.zip" -p plan.json -o out-streamed.zip --no-estimate --interpolation cubic-local
measure "reconstruct --workers 2 (tiles + streamed export)" \
  "$btf" reconstruct -i "s$size.zip" -p plan.json -o out-workers.zip --no-estimate --interpolation cubic-local --workers 2 --store store
measure "export alone (from the workers' store)" \
  "$btf" export --from store -o out-export.zip
cmp out-memory.zip out-streamed.zip
cmp out-memory.zip out-workers.zip
cmp out-memory.zip out-export.zip
bytes=$(stat -c %s out-memory.zip)
start=$(date +%s.%N)
dd if=/dev/zero of=dd.bin bs=4M count=$(( (bytes + 4194303) / 4194304 )) conv=fdatasync status=none
end=$(date +%s.%N)
rm -f dd.bin
printf '| %s | dd of the output size (%.0f MB, fdatasync) | %.2f | - |\n' "$size" "$(echo "$bytes / 1000000" | bc -l)" "$(echo "$end - $start" | bc -l)"
echo "(all four outputs are byte-identical)"
