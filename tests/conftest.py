"""Shared fixtures: small seeded scenes, the shared real-data folder, a CLI runner."""

from __future__ import annotations

import contextlib
import io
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


def cli(argv: list[str], cwd: Path) -> tuple[int, str, str]:
    """`mobivio ARGV` in this process: (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    old = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                from backend.cli import main

                code = main(argv)
            except SystemExit as exc:  # argparse
                code = int(exc.code or 0)
    finally:
        os.chdir(old)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="session")
def tiny_seq(tmp_path_factory) -> Path:
    """2 s of hand-held mono at 30 Hz, 320x240, static start (built once)."""
    root = tmp_path_factory.mktemp("corpus")
    out = root / "seq"
    code, _, err = cli(
        [
            "simulate",
            str(out),
            "--seed",
            "2",
            "--set",
            "duration_s=2.0",
            "--set",
            "camera.width=320",
            "--set",
            "camera.height=240",
            "--set",
            "camera.intrinsics=[250, 250, 159.5, 119.5]",
            "--set",
            "motion.handheld.static_start_s=0.6",
        ],
        root,
    )
    assert code == 0, err
    return out
