"""Shared fixtures: the `diffmorl` binary (for runs to compare with) and a scratch dir."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def cli():
    """Runs the workspace's `diffmorl` binary (built by the test script) and returns stdout."""
    binary = os.environ.get("DIFFMORL_BIN", str(ROOT / "target" / "release" / "diffmorl"))
    if not os.path.exists(binary):
        pytest.fail(f"{binary} is missing: build it with cargo build --release -p diffmorl")

    def run(*args):
        out = subprocess.run([binary, *map(str, args)], capture_output=True, text=True)
        if out.returncode != 0:
            raise AssertionError(f"diffmorl {' '.join(map(str, args))} failed:\n{out.stderr}")
        return out.stdout

    return run
