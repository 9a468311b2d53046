#!/usr/bin/env bash
# Builds the binaries here and the images around them, FROM scratch (no
# registry needed): btf:local (the btf binary: coordinator, worker, CLI) and
# btf-s3:local (the s3s-fs S3-compatible server, plus btf for its health
# probe). The binaries are dynamically linked against glibc; the script
# copies exactly the shared libraries `ldd` lists (and the loader) into each
# image's root filesystem, at the same paths.
set -Eeuo pipefail
# A failing command names itself (no silent exit under set -e; issue 20).
trap 'rc=$?; echo "build-images.sh: line $LINENO: \"$BASH_COMMAND\" failed with status $rc" >&2' ERR
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR=never

echo "== building btf (release)"
cargo build --release --bin btf
if ! command -v s3s-fs >/dev/null 2>&1; then
    echo "== installing s3s-fs 0.14.1"
    cargo install s3s-fs --version 0.14.1 --features binary --locked --quiet
fi

stage=target/deploy
rm -rf "$stage"

# rootfs <dir> <binary>...: the binaries under /usr/local/bin plus their libraries.
rootfs() {
    local dir=$1; shift
    mkdir -p "$dir/usr/local/bin" "$dir/tmp" "$dir/etc"
    chmod 1777 "$dir/tmp"
    for bin in "$@"; do
        cp "$bin" "$dir/usr/local/bin/"
        # Line tables are for local profiling, not for images.
        if command -v strip >/dev/null 2>&1; then strip --strip-debug "$dir/usr/local/bin/$(basename "$bin")"; fi
        ldd "$bin" | grep -o '/[^ ]*' | while read -r lib; do
            mkdir -p "$dir$(dirname "$lib")"
            cp -L "$lib" "$dir$lib"
        done
    done
    # Name resolution through /etc/hosts and DNS (glibc ≥ 2.34 has both built in).
    printf 'hosts: files dns\n' > "$dir/etc/nsswitch.conf"
    printf 'root:x:0:0:root:/:/usr/local/bin/btf\nnobody:x:65534:65534:nobody:/:/usr/local/bin/btf\n' > "$dir/etc/passwd"
}

rootfs "$stage/btf/rootfs" target/release/btf
mkdir -p "$stage/btf/rootfs/data" "$stage/btf/rootfs/store"
cp deploy/Dockerfile.scratch "$stage/btf/Dockerfile"
DOCKER_BUILDKIT=0 docker build -q -t btf:local "$stage/btf"

rootfs "$stage/s3/rootfs" "$(command -v s3s-fs)" target/release/btf
# The bucket the compose cluster uses is a folder of the server's root; a new
# named volume is initialised from the image, so the bucket exists at start.
mkdir -p "$stage/s3/rootfs/data/btf"
cp deploy/Dockerfile.s3.scratch "$stage/s3/Dockerfile"
DOCKER_BUILDKIT=0 docker build -q -t btf-s3:local "$stage/s3"

docker image ls --format '{{.Repository}}:{{.Tag}} {{.Size}}' | grep -E '^btf(-s3)?:local'
