#!/usr/bin/env bash
# The compose cluster tested for real: build the images, bring up s3 + a
# coordinator + two workers, reconstruct a shared-data BTF through S3 and
# compare it with a single-process reconstruction, then kill one worker
# container in the middle of a second job and check that the job still
# completes with the same result. Everything is brought down on exit, also
# on failure (the last compose logs go to target/compose/logs.txt).
set -Eeuo pipefail
# Any failing command names itself: a silent exit under `set -e` (issue 20)
# cannot happen again. -E carries the trap into functions and subshells.
trap 'rc=$?; echo "compose-test.sh: line $LINENO: \"$BASH_COMMAND\" failed with status $rc" >&2' ERR
cd "$(dirname "$0")/.."
root=$PWD
data=$(realpath "${BTF_SHARED_DATA:-../shared/data}")
work=$root/target/compose
rm -rf "$work"; mkdir -p "$work"
btf=$root/target/release/btf

./deploy/build-images.sh

token=$work/cluster-token
head -c 32 /dev/urandom | base64 | tr -d '/+=\n' > "$token"
cp "$token" deploy/cluster-token
BTF_S3_SECRET_KEY=$(head -c 24 /dev/urandom | base64 | tr -d '/+=\n')
export BTF_S3_SECRET_KEY
export BTF_DATA=$data BTF_COORDINATOR_PORT=${BTF_COORDINATOR_PORT:-50151} BTF_S3_PORT=${BTF_S3_PORT:-8114}
dc() { docker-compose -p btfci -f deploy/docker-compose.yml "$@"; }
cleanup() {
    dc logs --no-color --tail 200 > "$work/logs.txt" 2>&1 || true
    dc down -v --remove-orphans >/dev/null 2>&1 || true
    rm -f deploy/cluster-token
}
trap cleanup EXIT

echo "== compose up (s3, coordinator, 2 workers)"
dc up -d --scale worker=2
coord=127.0.0.1:$BTF_COORDINATOR_PORT
for i in $(seq 1 60); do
    if "$btf" health --coordinator "$coord" --token-file "$token" >/dev/null 2>&1; then break; fi
    [ "$i" = 60 ] && { echo "coordinator not healthy after 60 s"; exit 1; }
    sleep 1
done
# The host talks to the same S3 server through its published port.
export AWS_ENDPOINT_URL=http://127.0.0.1:$BTF_S3_PORT AWS_ACCESS_KEY_ID=btfaccess \
       AWS_SECRET_ACCESS_KEY=$BTF_S3_SECRET_KEY AWS_REGION=us-east-1
input=leather-dark-32.ubo2003.zip
"$btf" plan --input "$data/$input" -o "$work/plan.json"

run_job() { # id tile compression
    "$btf" submit --coordinator "$coord" --token-file "$token" --job-id "$1" \
        --input "/data/$input" --plan "$work/plan.json" --output "s3://btf/jobs/$1" \
        --tile "$2" --tile-compression "$3" "${@:4}"
}
check_job() { # id tile
    "$btf" reconstruct -i "$data/$input" -p "$work/plan.json" -o "$work/reference-$2" --tile "$2" >/dev/null
    "$btf" export --from "s3://btf/jobs/$1" -o "$work/$1"
    diff -r -q "$work/reference-$2" "$work/$1"
    echo "job $1: output equals the single-process reconstruction"
}

echo "== job 1: through S3, compared with a single-process reconstruction"
timeout 300 bash -c "$(declare -f run_job); btf='$btf' coord='$coord' token='$token' input='$input' work='$work'; run_job compose-1 8 rle --json" 
check_job compose-1 8

echo "== job 2: one worker container killed mid-job"
run_job compose-2 4 zip --no-wait
# No pipelines here: with pipefail a reader that stops early (head -1) can
# make its writer die of SIGPIPE, which bash reports with no message.
job_status() { "$btf" status --coordinator "$coord" --token-file "$token" --job compose-2 --json; }
json_field() { # json key... → the value at that path
    python3 -c 'import functools, json, sys; print(functools.reduce(lambda v, k: v[k], sys.argv[2:], json.loads(sys.argv[1])))' "$@"
}
done_tiles=0
for i in $(seq 1 600); do
    status=$(job_status)
    done_tiles=$(json_field "$status" tiles done)
    [ "$done_tiles" -ge 2 ] && break
    sleep 0.1
done
workers=$(dc ps -q worker)
victim=${workers%%$'\n'*}
[ -n "$victim" ] || { echo "no worker container to kill: docker-compose ps -q worker printed nothing"; exit 1; }
docker kill "$victim" >/dev/null
echo "killed worker container ${victim:0:12} after $done_tiles tiles"
for i in $(seq 1 300); do
    status=$(job_status)
    state=$(json_field "$status" state)
    case $state in
        succeeded) break ;;
        failed|cancelled) echo "job 2 $state: $status"; exit 1 ;;
    esac
    [ "$i" = 300 ] && { echo "job 2 did not finish in 300 s: $status"; exit 1; }
    sleep 1
done
echo "job 2: $status"
python3 -c 'import json,sys; s=json.loads(sys.argv[1]); assert s["tiles"]["done"]==s["tiles"]["total"]==64, s' "$status"
check_job compose-2 4
echo "== compose cluster test passed"
