"""The `shaketable` binary for tests that compare against the Rust CLI (one place builds it)."""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@functools.lru_cache(maxsize=None)
def shaketable_binary() -> Path:
    """`SHAKETABLE_BIN`, or the binary cargo builds (or finds up to date) in the test profile,
    so a stale binary can never stand in for the current Rust code."""
    env = os.environ.get("SHAKETABLE_BIN")
    if env:
        return Path(env)
    cargo = shutil.which("cargo")
    if cargo is None:
        pytest.fail("no shaketable binary: set SHAKETABLE_BIN or install cargo")
    subprocess.run(
        [cargo, "build", "--quiet", "--profile", "test", "-p", "shaketable-controller"],
        cwd=ROOT,
        check=True,
    )
    target = Path(os.environ.get("CARGO_TARGET_DIR") or ROOT / "target")
    return target / "debug" / "shaketable"
