"""Phone-grade camera effects of the simulator: rolling shutter rows at their own
time, exposure and auto-exposure timing, clock offset on the written stamps."""

from __future__ import annotations

import cv2
import numpy as np

from frontend.camera import project
from frontend.geometry import exp_so3, inverse, make_pose
from frontend.sim.camera_effects import (
    AutoExposureConfig,
    CameraEffectsConfig,
    exposure_times,
    photometric,
)
from frontend.sim.scene import Face, Renderer
from frontend.types import CameraModel

CAMERA = CameraModel.from_intrinsics(
    640, 480, [500, 500, 319.5, 239.5], "radial-tangential", [-0.25, 0.07, 2e-4, 2e-5]
)


def _pose(t: np.ndarray) -> np.ndarray:
    """A camera turning at 3 rad/s about its y axis and sliding at 1 m/s."""
    t = np.atleast_1d(t)
    R = np.stack([exp_so3(np.array([0.02, 3.0 * ti, 0.03])) for ti in t])
    return make_pose(R, np.column_stack([0.1 + t, 0.05 + 0 * t, 0.1 + 0 * t]))


def test_rolling_shutter_rows_imaged_at_their_own_time():
    """Checkerboard corners of a rolling-shutter render (30 ms readout) sit where the
    pose at their row's own time projects them, within 0.5 px; the global-shutter
    projection (the middle row's pose) is more than 3 px off, so a renderer that
    ignored the per-row poses fails."""
    square = 20
    board = np.indices((6, 8)).sum(0) % 2 * 200 + 25
    texture = np.kron(board, np.ones((square, square))).astype(np.float32)
    face = Face(
        np.array([-0.2, -0.15, 1.0]),
        np.array([1.0, 0, 0]),
        np.array([0, 1.0, 0]),
        (0.4, 0.3),
        texture,
    )
    renderer = Renderer([face], ambient=1.0)
    conf = CameraEffectsConfig(readout_s=0.03)
    t_frame = 0.0
    times = exposure_times(t_frame, CAMERA.height, conf)[0]
    image, _ = renderer.render(CAMERA, _pose(times))
    corners = np.array(
        [
            [-0.2 + 0.05 * i, -0.15 + 0.05 * j, 1.0]
            for j in range(1, 6)
            for i in range(1, 8)
        ]
    )

    def project_at(t: float, p: np.ndarray) -> np.ndarray:
        cam_from_world = inverse(_pose(np.array([t]))[0])
        return project(
            CAMERA, (cam_from_world[:3, :3] @ p + cam_from_world[:3, 3])[None]
        )[0]

    rs, gs = [], []
    for p in corners:
        uv = project_at(t_frame, p)
        for _ in range(10):  # the row a point lands on depends on that row's time
            uv = project_at(t_frame + conf.readout_s * (uv[1] / CAMERA.height - 0.5), p)
        rs.append(uv)
        gs.append(project_at(t_frame, p))
    rs, gs = np.array(rs), np.array(gs)
    inside = (rs > 10).all(1) & (rs[:, 0] < 630) & (rs[:, 1] < 470)
    assert inside.sum() >= 20
    found = cv2.cornerSubPix(
        image,
        rs[inside].astype(np.float32).reshape(-1, 1, 2),
        (5, 5),
        (-1, -1),
        (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4),
    ).reshape(-1, 2)
    assert np.abs(found - rs[inside]).max() < 0.5
    assert np.abs(found - gs[inside]).max() > 3.0


def test_exposure_times_and_auto_exposure():
    """Blur samples span the exposure around each row's time; the auto-exposure gain
    swings smoothly within its amplitude and steps, and is exactly 1 when off."""
    conf = CameraEffectsConfig(readout_s=0.02, exposure_s=0.008, blur_samples=4)
    t = exposure_times(1.0, 480, conf)
    assert t.shape == (4, 480)
    np.testing.assert_allclose(t.mean(0)[[0, 240]], [1.0 - 0.01, 1.0], atol=1e-12)
    np.testing.assert_allclose(t[-1] - t[0], 0.006, atol=1e-12)  # (S-1)/S * exposure
    frames = np.arange(0, 20, 1 / 30)
    ae = AutoExposureConfig(enabled=True, gain_amplitude=0.4, step_rate_hz=0.0)
    gain, offset = photometric(frames, ae, np.random.default_rng(0))
    assert 0.6 - 1e-9 <= gain.min() < 0.7 and 1.3 < gain.max() <= 1.4 + 1e-9
    assert np.abs(np.diff(gain)).max() < 0.02  # smooth at 30 Hz
    stepped, _ = photometric(
        frames,
        AutoExposureConfig(enabled=True, step_rate_hz=1.0),
        np.random.default_rng(1),
    )
    assert np.abs(np.diff(stepped)).max() > 0.1  # at least one step
    off, zero = photometric(frames, AutoExposureConfig(), np.random.default_rng(0))
    assert np.all(off == 1.0) and np.all(zero == 0.0)


def test_rolling_shutter_and_clock_offset_compensated(tmp_path):
    """A mono tablet sequence with a 30 ms rolling-shutter readout and image stamps
    15 ms late (td = -0.015 s): with the readout and td given (timing.*) the ATE is
    well under half of the uncompensated one (measured separately on 8 s: readout
    alone 1.04 -> 0.26 cm, td alone 3.05 -> 0.24 cm); td estimated online as a
    smoother state from a prior of 0 reaches the truth and buys the same."""
    from backend.config import load_pipeline_config
    from backend.evaluation.metrics import ate
    from backend.vio.pipeline import run
    from frontend.datasets import load_sequence
    from frontend.datasets.device import load_device

    from .conftest import run_cli

    out = tmp_path / "rs"
    result = run_cli(
        "simulate", str(out), "--preset", "tablet", "--seed", "5",
        "--set", "duration_s=6.0", "--set", "camera.effects.readout_s=0.03",
        "--set", "camera.effects.td_s=-0.015",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    seq = load_sequence(out)
    noise = load_device(out / "device.yaml")
    errors = {}
    for name, sets in (
        ("raw", ["timing.estimate_td=off"]),
        (
            "compensated",
            ["timing.readout_s=0.03", "timing.td_s=-0.015", "timing.estimate_td=off"],
        ),
    ):
        res = run(load_pipeline_config([], sets), seq, noise)
        a = ate(seq.ground_truth, res.trajectory, interpolate_reference=True)
        errors[name] = a.trans_stats["rmse"]
    assert errors["compensated"] < 0.4 * errors["raw"], errors
    assert errors["compensated"] < 0.01, errors
    # td estimated from a prior of 0 (td 0 would leave the raw error): measured
    # -14.93 ms at the end, ATE 0.29 cm (known td 0.31 cm, td 0: 1.19 cm)
    res = run(
        load_pipeline_config([], ["timing.readout_s=0.03", "timing.estimate_td=true"]),
        seq,
        noise,
    )
    a = ate(seq.ground_truth, res.trajectory, interpolate_reference=True)
    assert abs(res.keyframe_td[-1] + 0.015) < 3e-4, res.keyframe_td[-1]
    assert a.trans_stats["rmse"] < 0.4 * errors["raw"], (a.trans_stats, errors)


def _sim_preset(name: str):
    from backend.resources import sim_preset_path
    from frontend.config import layered
    from frontend.sim import SimulatorConfig

    return layered(SimulatorConfig, [sim_preset_path(name)], [], {"trajectory_path"})


def test_phone_preset_is_the_issues_and_uncalibrated_adds_the_extrinsics():
    """`phone` as issue #14 specifies it: tablet IMU, mono 30 Hz, 20-30 ms readout,
    td 10-20 ms late, 5-10 ms exposure, auto exposure, intrinsics 0.3-0.5 % off, and
    the extrinsics as rendered; `phone_uncalibrated` is the same but for a written
    extrinsic error (the same seed then renders the same images)."""
    import dataclasses

    from backend.resources import device_path
    from frontend.datasets.device import load_device

    phone = _sim_preset("phone")
    e = phone.camera.effects
    assert load_device(device_path(phone.imu.device)).rate_hz == 48.53
    assert phone.camera.rate_hz == 30.0 and not phone.camera.stereo
    assert 0.020 <= e.readout_s <= 0.030 and 0.005 <= e.exposure_s <= 0.010
    assert -0.020 <= e.td_s <= -0.010 and e.auto_exposure.enabled
    assert 0.003 <= e.intrinsics_error <= 0.005
    assert e.extrinsics_rotation_error_deg == 0 == e.extrinsics_translation_error_m
    unc = _sim_preset("phone_uncalibrated")
    u = unc.camera.effects
    assert u.extrinsics_rotation_error_deg > 0 and u.extrinsics_translation_error_m > 0
    same = dataclasses.replace(
        u, extrinsics_rotation_error_deg=0.0, extrinsics_translation_error_m=0.0
    )
    assert (
        dataclasses.replace(unc, camera=dataclasses.replace(unc.camera, effects=same))
        == phone
    )
