"""`mobivio calibrate`: target-free camera-IMU rotation, td and gyro bias, checked
against the simulator's truth (simulation.yaml keeps the rendered calibration and
the clock offset; the sequence's sensor.yaml holds a rotation perturbed by 2 deg per
axis) on a camera turning in place, and the refusal on a motion about one axis."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from backend.stages import simulate_sequence
from frontend.datasets import load_sequence
from frontend.datasets.kalibr import read_camchain
from frontend.geometry import log_so3
from frontend.sim.turning import TABLET_ROT, turning_in_place, turning_simulation

from .conftest import cli, shared

TD_S = -0.015
BODY_FROM_CAM_ROT = TABLET_ROT  # the simulator's default, rendered


def _simulate(tmp: Path, kind: str, seed: int = 0) -> Path:
    turning_in_place(tmp / f"{kind}.txt", kind)
    conf = turning_simulation(f"{kind}.txt", TD_S)
    (tmp / f"{kind}.yaml").write_text(yaml.safe_dump(conf))
    out = tmp / f"seq_{kind}"
    simulate_sequence(out, "tablet", tmp / f"{kind}.yaml", seed=seed)
    truth = yaml.safe_load((out / "simulation.yaml").read_text())
    rendered = np.array(truth["camera"]["body_from_cam"]).reshape(4, 4)[:3, :3]
    assert np.allclose(rendered, BODY_FROM_CAM_ROT)
    return out


@pytest.fixture(scope="module")
def all_axes(tmp_path_factory) -> Path:
    return _simulate(tmp_path_factory.mktemp("calib_all"), "all")


@pytest.fixture(scope="module")
def pan(tmp_path_factory) -> Path:
    return _simulate(tmp_path_factory.mktemp("calib_pan"), "pan")


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(log_so3(a.T @ b))))


def test_all_axes_recover_rotation_and_td(all_axes, tmp_path):
    """Turning about all axes: the rotation within 0.3 deg and td within 1 ms of
    the truth (measured over seeds 0-2: <= 0.014 deg, <= 0.043 ms), from a written
    rotation 2 deg per axis
    off; the camchain is written and read back by the Kalibr reader."""
    out = tmp_path / "calib"
    code, text, err = cli(["calibrate", str(all_axes), "--out", str(out)], tmp_path)
    assert code == 0, err
    chain = read_camchain(out / "camchain-imucam.yaml")
    cam = chain.cameras[0]
    written = load_sequence(all_axes).cameras[0].body_from_cam[:3, :3]
    assert _angle_deg(written, BODY_FROM_CAM_ROT) > 1.0  # the start is off
    assert _angle_deg(cam.body_from_cam[:3, :3], BODY_FROM_CAM_ROT) < 0.3
    assert abs(chain.td_s - TD_S) < 0.001
    info = json.loads((out / "calibration.json").read_text())
    assert info["fit"]["observable_xyz_cam"] == [True, True, True]
    assert info["fit"]["td_observable"]
    assert info["camchain_written"]
    ref = info["residual_written_calibration_deg"]["rms"]
    assert info["fit"]["residual_rms_deg"] < 0.5 * ref
    assert "x | " in (out / "report.md").read_text()
    assert (out / "figures" / "calibration.png").stat().st_size > 10_000


def test_one_axis_refuses_the_rotation_about_it(pan, tmp_path):
    """A pan about the camera's y axis: x and z are reported as not excited, the
    rotation about y as unobservable and no camchain is written; td is still
    recovered (measured <= 0.12 ms off, seeds 0-2). With `unobservable=prior` the
    camchain is written, with the written rotation about y."""
    out = tmp_path / "calib"
    code, text, err = cli(["calibrate", str(pan), "--out", str(out)], tmp_path)
    assert code == 0, err
    assert "y UNOBSERVABLE" in text and "NOT written" in text
    assert not (out / "camchain-imucam.yaml").exists()
    info = json.loads((out / "calibration.json").read_text())
    fit = info["fit"]
    assert fit["observable_xyz_cam"][1] is False
    rates = fit["excitation_rms_rad_s_xyz_cam"]
    assert rates[1] > 0.3 and rates[0] < 0.05 and rates[2] < 0.05
    assert abs(fit["td_s"] - TD_S) < 0.001
    report = (out / "report.md").read_text()
    assert "| x | " in report and "| no |" in report and "**unobservable**" in report

    out2 = tmp_path / "calib_prior"
    code, text, err = cli(
        ["calibrate", str(pan), "--out", str(out2), "--set", "unobservable=prior"],
        tmp_path,
    )
    assert code == 0, err
    chain = read_camchain(out2 / "camchain-imucam.yaml")
    written = load_sequence(pan).cameras[0].body_from_cam[:3, :3]
    got = chain.cameras[0].body_from_cam[:3, :3]
    about_y = log_so3(written.T @ got)[1]
    assert abs(np.degrees(about_y)) < 0.05  # held at the prior about y


def test_bad_input_is_one_line(tmp_path):
    code, _, err = cli(["calibrate", str(tmp_path / "nothing")], tmp_path)
    assert code == 2 and len(err.strip().splitlines()) == 1, err


def test_real_clip(tmp_path):
    """karma.mp4 (GoPro HERO5 on a drone, yaw only in its last 1.5 s): td is
    observable from the whole clip, not from its first half (vibration only); only
    the camera's y axis is excited and no rotation axis is claimed (sigmas 0.3, 3.5,
    0.3 deg), so the camchain comes only with `unobservable=prior`; the residual is
    below that of GoPro's documented axes with td 0 (measured 0.022 vs 0.031 deg).
    `mobivio import VIDEO --calib` then writes the camchain's td and intrinsics."""
    video = shared("real/gopro_karma/karma.mp4")
    seq = tmp_path / "karma"
    lens = video.with_name("gyroflow_lens_profile_HERO5_Medium_2.7k.json")
    code, _, err = cli(["import", str(video), str(seq), "--lens", str(lens)], tmp_path)
    assert code == 0, err
    out = tmp_path / "calib"
    argv = ["calibrate", str(seq), "--lens", str(lens), "--out", str(out)]
    code, text, err = cli([*argv, "--set", "unobservable=prior"], tmp_path)
    assert code == 0, err
    info = json.loads((out / "calibration.json").read_text())
    fit = info["fit"]
    assert fit["td_observable"]
    assert fit["observable_xyz_cam"] == [False, False, False]
    assert "stated prior" in info["decision"]
    assert fit["residual_rms_deg"] < info["residual_written_calibration_deg"]["rms"]
    rates = fit["excitation_rms_rad_s_xyz_cam"]
    assert rates[1] > 0.05 and rates[0] < 0.05 and rates[2] < 0.05
    assert info["windows"][0]["fit"]["td_observable"] is False
    chain = out / "camchain-imucam.yaml"
    again = tmp_path / "karma_calibrated"
    code, _, err = cli(
        ["import", str(video), str(again), "--calib", str(chain)], tmp_path
    )
    assert code == 0, err
    calibrated = load_sequence(again)
    assert calibrated.td_s == pytest.approx(fit["td_s"], abs=1e-9)
    assert np.allclose(
        calibrated.cameras[0].model.intrinsics, info["camera"]["intrinsics"]
    )


def _bearings(rng: np.random.Generator, n: int, depth_m: tuple[float, float]):
    """n points in front of a camera at the origin: (unit bearings, points)."""
    xy = rng.uniform(-0.6, 0.6, (n, 2))
    z = rng.uniform(*depth_m, n)
    pts = np.column_stack([xy * z[:, None], z])
    return pts / np.linalg.norm(pts, axis=1, keepdims=True), pts


def test_pair_rotation_models_against_a_known_motion():
    """Noise-free bearings: the rotation-only fit is exact for a pure rotation
    (< 1e-9 rad); with a 5 cm sideways step at 1-3 m it is biased (measured 1.5
    deg) while the essential matrix's rotation is not (measured 4e-12 deg)."""
    from frontend.geometry import exp_so3
    from frontend.selfcal.rotations import essential_rotation, rotation_only

    rng = np.random.default_rng(3)
    cam0_from_cam1 = exp_so3(np.radians([1.0, -2.0, 0.5]))
    b0, pts0 = _bearings(rng, 200, (1.0, 3.0))
    for shift in (np.zeros(3), np.array([0.05, 0.0, 0.0])):
        pts1 = (pts0 - shift) @ cam0_from_cam1  # cam1 = cam0_from_cam1^T (p - t)
        b1 = pts1 / np.linalg.norm(pts1, axis=1, keepdims=True)
        fitted = rotation_only(b0, b1, 10)
        assert fitted is not None
        err = np.linalg.norm(log_so3(cam0_from_cam1.T @ fitted[0]))
        if not shift.any():
            assert err < 1e-9
            continue
        assert np.degrees(err) > 0.3
        R_e = essential_rotation(b0, b1, fitted[0], 1e-4)
        assert R_e is not None
        assert np.degrees(np.linalg.norm(log_so3(cam0_from_cam1.T @ R_e))) < 1e-6


def test_coarse_td_finds_a_known_shift():
    """Image rotations made from a gyro trace 23 ms later (t_imu = t_cam + td with
    td = -23 ms): the speed cross-correlation's peak is within 1 ms of it."""
    from frontend.selfcal.gyro_fit import coarse_td
    from frontend.selfcal.least_squares import Gyro
    from frontend.selfcal.rotations import ImageRotations
    from frontend.types import ImuSamples

    t = np.arange(0.0, 10.0, 0.005)
    w = np.column_stack(
        [np.sin(2 * np.pi * f * t + p) for f, p in ((0.4, 0), (0.7, 1), (1.1, 2))]
    )
    imu = ImuSamples(t, w, np.zeros_like(w))
    gyro = Gyro(imu)
    t0 = np.arange(1.0, 9.0, 1 / 30)
    t1 = t0 + 1 / 30
    td = -0.023
    rotvec = gyro.mean_rates(t0 + td, t1 + td) * (t1 - t0)[:, None]  # R_bc = I
    n = len(t0)
    rot = ImageRotations(t0, t1, rotvec, np.full(n, 50), np.zeros(n), np.zeros(n, bool))
    found, grid, corr = coarse_td(gyro, rot, 0.3, 0.001)
    assert abs(found - td) < 0.001
    assert np.nanmax(corr) > 0.99
