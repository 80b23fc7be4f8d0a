"""td estimated on rigs whose camera and IMU share a clock (issue 42): the estimate,
on by default, must stay near 0 after start-up instead of wandering off into
whatever error it can absorb. The smoother is never told td = 0: its prior is the
sequence's (0) with the default 20 ms sigma, so a wrong model of the shift (a sign,
the rolling-shutter row, a missing lever arm) shows up here as a few ms of td."""

from pathlib import Path

import numpy as np
import pytest

from backend.config import load_pipeline_config
from backend.vio.pipeline import run
from frontend.datasets.device import load_device
from frontend.datasets.euroc import load_sequence

from .conftest import run_cli

START_UP_S = 2.0
"""Keyframes this long after the first are past start-up. Measured on 4 s tablet
sequences (seeds 4 and 5, stereo and mono): |td| reaches 0.9-7.2 ms during the
first 1.6 s (alignment, the first windows), then at most 0.37 ms from 1.97 s on."""


@pytest.fixture(scope="module")
def synced(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("synced")
    paths = {}
    for rig in ("stereo", "mono"):
        out = root / rig
        result = run_cli(
            "simulate", str(out), "--preset", "tablet", "--seed", "4",
            "--set", "duration_s=4.0", "--set", f"camera.stereo={rig == 'stereo'}",
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        paths[rig] = out
    return paths


@pytest.mark.parametrize("rig", ["stereo", "mono"])
def test_td_stays_at_zero_on_a_synchronised_rig(rig, synced):
    """Measured (seed 4): max |td| after start-up 0.34 ms stereo, 0.27 ms mono; the
    bound is the issue's 0.5 ms (1.5x the measured, not 3x: the issue's floor). A td
    that settles at a phone's readout/2 (the middle-row error), or follows its
    prior's 20 ms sigma, fails. An estimator that never moves td from its prior
    would pass here; tests/test_camera_effects.py's -15 ms recovery catches that."""
    path = synced[rig]
    seq = load_sequence(path)
    noise = load_device(path / "device.yaml")
    res = run(load_pipeline_config([], ["parallel_frontend=false"]), seq, noise)
    assert res.td_estimated, "td estimation is on by default"
    assert len(res.segments) == 1
    t = res.keyframes.timestamps
    after = t >= t[0] + START_UP_S
    assert after.sum() >= 5, t
    td = np.asarray(res.keyframe_td)[after]
    assert np.abs(td).max() < 5e-4, td
    assert res.td_at_bound_keyframes == 0
