#!/usr/bin/env bash
# Runs every fuzz target for a bounded time (FUZZ_SECONDS, default 45) on its
# seeds: fuzz/corpus/<target> (small, in the repo; make_seeds.py rebuilds them
# from ../shared/data) plus, for the UBO2014 reader, the shared .btf file
# itself. New inputs go to a scratch corpus, not the repo. libFuzzer's memory
# limit (1 GiB per allocation) makes a header that gets its claim allocated a
# failure. Stable toolchain: no sanitizer (the code under test is safe Rust;
# libFuzzer still finds panics, overflows (debug assertions on) and
# allocations). Prints one line per target with its executions; any crash
# fails the run and leaves its input in fuzz/artifacts/<target>/.
set -Eeuo pipefail
# A failing command names itself (no silent exit under set -e; issue 20).
trap 'rc=$?; echo "fuzz/run.sh: line $LINENO: \"$BASH_COMMAND\" failed with status $rc" >&2' ERR
cd "$(dirname "$0")"
secs=${FUZZ_SECONDS:-45}
data=${BTF_SHARED_DATA:-../../shared/data}
export CARGO_TERM_COLOR=never
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --version 0.13.2 --locked --quiet
cargo fuzz build -O --debug-assertions --sanitizer none >/dev/null
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
mkdir -p "$scratch/shared-btf" && cp "$data/weave-gold-16.K16.btf" "$scratch/shared-btf/"
run_target() { # target → its log; exit status = libFuzzer's
    local target=$1 seeds=("corpus/$1")
    mkdir -p "$scratch/$target"
    [ "$target" = ubo2014 ] && seeds+=("$scratch/shared-btf")
    cargo fuzz run -O --debug-assertions --sanitizer none "$target" "$scratch/$target" "${seeds[@]}" -- \
        -max_total_time="$secs" -rss_limit_mb=2048 -malloc_limit_mb=1024 -timeout=20 -max_len=1048576 \
        >"$scratch/$target.log" 2>&1
}
# Two targets at a time: one per core.
targets=(ubo2014 archive_zip image_codecs slice_archive plan_json cluster_objects)
failed=0
for ((i = 0; i < ${#targets[@]}; i += 2)); do
    pids=()
    for t in "${targets[@]:i:2}"; do
        run_target "$t" & pids+=($!)
    done
    for j in "${!pids[@]}"; do
        t=${targets[i + j]}
        if ! wait "${pids[j]}"; then
            tail -40 "$scratch/$t.log"
            echo "fuzz target $t FAILED (input in fuzz/artifacts/$t/)"
            failed=1
        else
            echo "$t: $(grep -oE 'Done [0-9]+ runs in [0-9]+ second' "$scratch/$t.log" | tail -1) without a crash"
        fi
    done
done
exit $failed
