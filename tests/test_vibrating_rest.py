"""A mono start at rest with real rotor vibration keeps one segment (issue 41, item 3).

EuRoC V1_01 sits on the floor with its rotors running for its first 5 s, then takes
off. Its recorded IMU is replayed (`imu.source: recorded`) on images rendered along
its ground truth from 1 s (the replay's margin) for 7 s: 4 s of vibrating rest, then
flight. A still mono camera triangulates nothing, so the run holds on to the rest
only if the zero-velocity test says rest under the vibration (gyro sample std
0.012-0.078 rad/s). Measured on the same replay over 10 s (376x240): one segment,
static start, 10 zero-velocity keyframes; before the block test looked back over 4
blocks it lost track at 3.3 s ("vision_lost", 2 segments, 2 zero-velocity
keyframes).
That flight and hover are not rest is tests/test_zupt.py.
"""

from __future__ import annotations

import json
from pathlib import Path

from .conftest import cli, shared

V1_01 = "euroc/V1_01_micro/mav0"


def test_vibrating_rest_then_take_off_is_one_segment(tmp_path):
    root = shared(V1_01)
    seq, run = tmp_path / "seq", tmp_path / "run"
    sets = [
        "motion.source=file",
        f"motion.trajectory_path={root / 'state_groundtruth_estimate0' / 'data.csv'}",
        "motion.smoothing_s=0",
        "motion.start_s=1",
        "duration_s=7",
        "imu.source=recorded",
        f"imu.recording_path={root / 'imu0' / 'data.csv'}",
        "camera.stereo=false",
        "camera.width=376",
        "camera.height=240",
        "camera.intrinsics=[229, 229, 187.5, 119.5]",
    ]
    args = ["simulate", str(seq), "--preset", "euroc"]
    code, _, err = cli(args + sum((["--set", s] for s in sets), []), Path.cwd())
    assert code == 0, err
    code, _, err = cli(["run", str(seq), "--out", str(run)], Path.cwd())
    assert code == 0, err
    m = json.loads((run / "metrics.json").read_text())
    assert m["num_segments"] == 1, m["segments"]
    assert m["init_method"] == "static"
    assert m["zupt_keyframes"] >= 3  # measured 10 over 10 s, 2 without the fix
    # the run went on into the flight: it did not stop at the rest
    assert m["segments"][0]["end_reason"] == "end_of_sequence"
    assert m["ate"]["path_length_m"] > 0.5
