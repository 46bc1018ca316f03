"""Shared fixtures: the repository's paths and the `rove` binary built from the same tree."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo():
    return REPO


@pytest.fixture(scope="session")
def rove_bin():
    """The `rove` CLI of this tree: `$ROVE` if set, else `cargo build --release --bin rove`
    (a no-op after `cargo test --workspace --release`) in `$CARGO_TARGET_DIR`."""
    if os.environ.get("ROVE"):
        return pathlib.Path(os.environ["ROVE"])
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR",
                                         pathlib.Path.home() / ".cache/rove-target"))
    env = dict(os.environ, CARGO_TARGET_DIR=str(target))
    subprocess.run(["cargo", "build", "--release", "--bin", "rove", "--quiet"], cwd=REPO,
                   env=env, check=True)
    return target / "release" / "rove"
