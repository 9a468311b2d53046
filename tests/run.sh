#!/usr/bin/env bash
# The whole test suite: unit tests, integration tests (tests/*.rs), the
# independent numeric references (scipy, scikit-image), which need a
# Python venv: it is created in .venv on first use, and the Python
# package's tests (tests/python.sh: a fresh venv, pip install ./python).
set -Eeuo pipefail
# A failing command names itself (no silent exit under set -e; issue 20).
trap 'rc=$?; echo "tests/run.sh: line $LINENO: \"$BASH_COMMAND\" failed with status $rc" >&2' ERR
cd "$(dirname "$0")/.."

# The venv downloads while s3s-fs compiles (network against CPU): on a
# fresh machine the two took ~4 min one after the other.
venv_pid=
if ! .venv/bin/python -c "import numpy, scipy, skimage" 2>/dev/null; then
    echo "setting up .venv with the Python reference packages (tests/reference/requirements.txt):" \
        "once per checkout, a few minutes" >&2
    [ -x .venv/bin/python ] || python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check -r tests/reference/requirements.txt &
    venv_pid=$!
fi
export BTF_PYTHON="$PWD/.venv/bin/python"

# The cluster tests run against a real S3-compatible server on loopback
# (tests/cluster.rs starts it); install it once.
if ! command -v s3s-fs >/dev/null 2>&1; then
    echo "installing s3s-fs 0.14.1 (S3-compatible test server) with cargo install:" \
        "once per machine, several minutes on 2 cores; cargo shows its progress" >&2
    cargo install s3s-fs --version 0.14.1 --features binary --locked
fi
if [ -n "$venv_pid" ]; then
    wait "$venv_pid" || { echo "tests/run.sh: pip install -r tests/reference/requirements.txt failed" >&2; exit 1; }
fi
# The release profile: the suite is numeric (whole BTFs reconstructed,
# planned and compared), and it shares one build with the README's main
# command and the compose images instead of compiling everything twice
# (CI's time budget: docs/decisions/2026-12-17-release-test-profile.md).
cargo test --workspace --release "$@"
# The Python package (python/, btfkit) is tested from Python; with
# arguments (a subset of the Rust tests) it is left out.
if [ $# -eq 0 ]; then
    ./tests/python.sh
fi
