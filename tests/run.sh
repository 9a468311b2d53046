#!/usr/bin/env bash
# The whole test suite: unit tests, integration tests (tests/*.rs) and the
# independent numeric references (scipy, scikit-image), which need a
# Python venv: it is created in .venv on first use.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! .venv/bin/python -c "import numpy, scipy, skimage" 2>/dev/null; then
    echo "setting up .venv with the Python reference packages (tests/reference/requirements.txt)" >&2
    [ -x .venv/bin/python ] || python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check -r tests/reference/requirements.txt
fi
export BTF_PYTHON="$PWD/.venv/bin/python"
exec cargo test --workspace "$@"
