"""The dataset seam: a new format is one reader registered in one place."""

import json
import re

import numpy as np
import pytest

from backend.evaluation.trajectory_io import load_trajectory
from frontend.datasets import is_sequence, load_sequence, register_reader
from frontend.datasets.registry import readers, unregister_reader
from frontend.errors import MissingInputError
from frontend.noise import ImuNoiseModel
from frontend.types import ImuSamples, Sequence, Trajectory

from .conftest import ROOT


def _detect_fake(path):
    return (path / "fake.json").is_file()


def _load_fake(path):
    """A tiny made-up format: IMU rows and ground-truth positions in one JSON file."""
    data = json.loads((path / "fake.json").read_text())
    rows = np.asarray(data["imu"], dtype=float)
    imu = ImuSamples(rows[:, 0], rows[:, 1:4], rows[:, 4:7])
    positions = np.asarray(data["positions"], dtype=float)
    world_from_body = np.tile(np.eye(4), (len(positions), 1, 1))
    world_from_body[:, :3, 3] = positions
    gt = Trajectory(rows[: len(positions), 0], world_from_body)
    noise = ImuNoiseModel(
        name="fake",
        rate_hz=100.0,
        accel_sigma=np.full(3, 0.01),
        gyro_sigma=np.full(3, 1e-3),
    )
    return Sequence(path.name, path, imu, (), (), gt, noise)


@pytest.fixture
def fake_format(tmp_path):
    t = np.arange(10) * 0.01
    imu = np.column_stack([t, np.zeros((10, 3)), np.tile([0, 0, 9.81], (10, 1))])
    folder = tmp_path / "fake_seq"
    folder.mkdir()
    positions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]]
    (folder / "fake.json").write_text(
        json.dumps({"imu": imu.tolist(), "positions": positions})
    )
    register_reader("fake", _detect_fake, _load_fake, "folder with fake.json")
    yield folder
    unregister_reader("fake")


def test_registered_reader_is_chosen_by_content(fake_format, tmp_path):
    """Fails if load_sequence ignores the registry (e.g. EuRoC-only again): the fake
    folder has no mav0/ and would be rejected."""
    assert is_sequence(fake_format)
    seq = load_sequence(fake_format)
    assert seq.name == "fake_seq" and len(seq.imu.timestamps) == 10
    np.testing.assert_allclose(seq.imu.accel[3], [0, 0, 9.81])
    assert seq.noise is not None and seq.noise.name == "fake"
    # backend code reaches the reader through the seam too
    gt = load_trajectory(fake_format)
    np.testing.assert_allclose(gt.positions[2], [1.0, 2.0, 0.0])
    (tmp_path / "empty").mkdir()
    with pytest.raises(MissingInputError, match=r"euroc .*fake \(folder with"):
        load_sequence(tmp_path / "empty")
    assert not is_sequence(tmp_path / "empty")


def test_euroc_reader_still_default(sim_stereo_seq, fake_format):
    """Registering another format does not capture ASL folders; the EuRoC reader
    states the simulator's noise model (device.yaml), which the run then uses."""
    assert [r.name for r in readers()][:1] == ["euroc"]
    seq = load_sequence(sim_stereo_seq)
    assert len(seq.cameras) == 2 and seq.ground_truth is not None
    assert seq.noise is not None and seq.noise.rate_hz == pytest.approx(48.53)


def test_no_asl_layout_outside_the_euroc_reader():
    """Library code names `mav0` only in the EuRoC reader and writer (the seam's one
    place)."""
    allowed = {
        ROOT / "frontend" / "datasets" / "euroc.py",
        ROOT / "frontend" / "datasets" / "euroc_write.py",
    }
    offenders = [
        str(p.relative_to(ROOT))
        for folder in ("frontend", "backend", "scripts")
        for p in (ROOT / folder).rglob("*.py")
        if p not in allowed and re.search(r"\bmav0\b", p.read_text())
    ]
    assert offenders == []
