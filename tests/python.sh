#!/usr/bin/env bash
# The Python package's suite (python/tests, pytest): `pip install ./python`
# in a fresh venv, exactly as a lab installs it (maturin is fetched by pip
# as the build backend; cargo builds the extension in release), then its
# tests against the `btf` binary (BTF_BIN, default target/release/btf, the
# profile tests/run.sh builds).
set -Eeuo pipefail
trap 'rc=$?; echo "tests/python.sh: line $LINENO: \"$BASH_COMMAND\" failed with status $rc" >&2' ERR
cd "$(dirname "$0")/.."

venv=target/btfkit-venv
echo "python package: fresh venv $venv, pip install ./python[test] (builds the extension, ~2 min on 2 cores)" >&2
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check "./python[test]"
[ -n "${BTF_BIN:-}" ] || { cargo build --release --quiet --bin btf; export BTF_BIN="${CARGO_TARGET_DIR:-$PWD/target}/release/btf"; }
# Run from python/ so `import btfkit` is the installed package.
cd python && exec "../$venv/bin/python" -m pytest -q tests
