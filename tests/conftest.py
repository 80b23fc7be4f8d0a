"""Shared fixtures: small seeded scenes, the shared real-data folder, a CLI runner."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"
DEVICES = ROOT / "configs" / "devices"


def shared(relative: str) -> Path:
    """A path in ../shared/data, or skip the test with the reason; under CI=true
    (CI has the data) a missing path fails the test instead."""
    path = SHARED_DATA / relative
    if not path.exists():
        reason = f"real data not available: {path} (see ../shared/data/README.md)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"{reason}; CI=true requires it")
        pytest.skip(reason)
    return path


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run `mobivio ARGS` in a subprocess, capturing output."""
    return subprocess.run(
        [sys.executable, "-m", "backend.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        timeout=600,
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def tablet_noise():
    from frontend.datasets.device import load_device

    return load_device(DEVICES / "asus_tf201.yaml")


@pytest.fixture(scope="session")
def sim_stereo_seq(tmp_path_factory) -> Path:
    """A 3 s hand-held stereo sequence (tablet motion, 30 Hz) written by the CLI."""
    out = tmp_path_factory.mktemp("sim") / "stereo"
    result = run_cli(
        "simulate",
        str(out),
        "--preset",
        "tablet",
        "--seed",
        "1",
        "--set",
        "duration_s=3.0",
        "--set",
        "camera.stereo=true",
        "--set",
        "motion.handheld.static_start_s=0.2",
    )
    assert result.returncode == 0, result.stderr
    return out
