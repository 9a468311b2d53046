"""Fixtures of the btfkit tests: the shared data (../shared/data beside the
checkout, or BTF_SHARED_DATA) and the `btf` binary the values are checked
against (BTF_BIN, else target/release/btf or target/debug/btf)."""

import json
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


def _shared_data() -> pathlib.Path:
    return pathlib.Path(os.environ.get("BTF_SHARED_DATA", REPO.parent / "shared" / "data"))


def _btf_binary() -> pathlib.Path:
    if "BTF_BIN" in os.environ:
        return pathlib.Path(os.environ["BTF_BIN"])
    # The release binary first: tests/run.sh builds the suite in release.
    for profile in ("release", "debug"):
        p = REPO / "target" / profile / "btf"
        if p.exists():
            return p
    raise RuntimeError("no btf binary: build it (cargo build) or set BTF_BIN")


@pytest.fixture(scope="session")
def data() -> pathlib.Path:
    d = _shared_data()
    assert d.is_dir(), f"shared data not found at {d} (set BTF_SHARED_DATA)"
    return d


class Cli:
    """Runs the btf binary; `json_out` parses the last stdout line."""

    def __init__(self, path: pathlib.Path):
        self.path = path

    def run(self, *args, check=True):
        r = subprocess.run([str(self.path), *map(str, args)], capture_output=True, text=True)
        if check and r.returncode != 0:
            raise AssertionError(f"btf {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stderr}")
        return r

    def json_out(self, *args):
        return json.loads(self.run(*args).stdout.strip().splitlines()[-1])


@pytest.fixture(scope="session")
def cli() -> Cli:
    return Cli(_btf_binary())
