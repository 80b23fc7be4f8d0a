import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from backend.resources import sim_presets
from frontend.camera import project
from frontend.datasets import load_sequence
from frontend.datasets.tum import read_tum
from frontend.geometry import inverse, log_so3, make_pose
from frontend.sim import SimulatorConfig, simulate
from frontend.sim.handheld import HandheldConfig
from frontend.sim.integrate import integrate_rk4
from frontend.sim.scene import Face, Renderer
from frontend.sim.simulate import ImuSimConfig, MotionConfig, MotionSource
from frontend.types import CameraModel

from .conftest import run_cli, shared

CAMERA = CameraModel.from_intrinsics(
    640, 480, [500, 500, 319.5, 239.5], "radial-tangential", [-0.25, 0.07, 2e-4, 2e-5]
)


def relative_error(motion, t0, t1):
    """RK4-integrate the continuous IMU of `motion` over [t0, t1] vs its own poses."""
    s0, s1 = motion.state(np.array([t0])), motion.state(np.array([t1]))

    def signal(t):
        s = motion.state(np.array([t]))
        return s.gyro[0], s.specific_force[0]

    pose, velocity = integrate_rk4(
        signal, t0, t1, s0.world_from_body[0], s0.velocity[0], 2e-3
    )
    truth = inverse(s0.world_from_body[0]) @ s1.world_from_body[0]
    est = inverse(s0.world_from_body[0]) @ pose
    err_m = np.linalg.norm(est[:3, 3] - truth[:3, 3])
    err_rad = np.linalg.norm(log_so3(est[:3, :3].T @ truth[:3, :3]))
    return err_m, err_rad, np.linalg.norm(velocity - s1.velocity[0])


def test_handheld_imu_integrates_to_ground_truth(tablet_noise):
    conf = SimulatorConfig(duration_s=6.0, imu=ImuSimConfig(use_noise=False))
    sim = simulate(conf, tablet_noise)
    state = sim.motion.state(np.linspace(2.0, 6.0, 200))
    assert np.abs(state.gyro).max() > 0.2  # really moving and turning
    for t0 in (2.0, 3.5, 4.9):
        err_m, err_rad, err_v = relative_error(sim.motion, t0, t0 + 1.0)
        assert err_m < 1e-3 and err_rad < 1e-3 and err_v < 1e-3
        assert err_m < 1e-6  # in fact exact to RK4 precision


def test_file_motion_integrates_to_ground_truth(tablet_noise):
    traj = read_tum(shared("groundtruth/euroc/V1_02_medium.txt"))
    conf = SimulatorConfig(
        duration_s=8.0,
        motion=MotionConfig(
            source=MotionSource.FILE, start_s=10.0, trajectory_path="x"
        ),
        imu=ImuSimConfig(use_noise=False, rate_hz=200.0),
    )
    sim = simulate(conf, tablet_noise, traj)
    for t0 in (1.0, 6.0):
        err_m, err_rad, _ = relative_error(sim.motion, t0, t0 + 1.0)
        assert err_m < 1e-6 and err_rad < 1e-6
    # the smoothed spline stays close to the real path it came from
    src = traj.positions[
        (traj.timestamps - traj.timestamps[0] > 11)
        & (traj.timestamps - traj.timestamps[0] < 17)
    ]
    sim_p = sim.ground_truth.positions
    offset = sim_p.mean(0) - traj.positions[
        (traj.timestamps - traj.timestamps[0] >= 10)
        & (traj.timestamps - traj.timestamps[0] <= 18)
    ].mean(0)
    d = np.min(np.linalg.norm(src[:, None] - (sim_p - offset)[None], axis=2), axis=1)
    assert np.median(d) < 0.05


def test_written_imu_matches_motion_and_noise_statistics(tablet_noise):
    conf = SimulatorConfig(
        duration_s=400.0,
        motion=MotionConfig(
            handheld=HandheldConfig(
                amplitude_m=(0, 0, 0),
                target_amplitude_m=(0, 0, 0),
                tremor_amplitude_m=0.0,
                roll_amplitude_deg=0.0,
            )
        ),
    )
    sim = simulate(conf, tablet_noise)
    imu = sim.imu.samples
    exact = sim.motion.state(imu.timestamps)
    residual = imu.accel - exact.specific_force - sim.imu.accel_bias
    np.testing.assert_allclose(residual.std(0), tablet_noise.accel_sigma, rtol=0.05)
    residual = imu.gyro - exact.gyro - sim.imu.gyro_bias
    np.testing.assert_allclose(residual.std(0), tablet_noise.gyro_sigma, rtol=0.05)
    # at rest and level the accelerometer reads +9.81 on the up axis (plus bias)
    assert np.linalg.norm(exact.specific_force, axis=1) == pytest.approx(9.81, abs=1e-9)
    assert imu.rate_hz == pytest.approx(48.53, rel=1e-6)
    # the bias random walk drifts as its density predicts
    drift = np.diff(sim.imu.accel_bias, axis=0).std(0) * np.sqrt(48.53)
    np.testing.assert_allclose(drift, tablet_noise.accel_random_walk, rtol=0.1)


def test_frames_not_aligned_with_imu(tablet_noise):
    sim = simulate(SimulatorConfig(duration_s=3.0), tablet_noise)
    imu_t = sim.imu.samples.timestamps
    gaps = np.min(np.abs(sim.frame_t[:, None] - imu_t[None]), axis=1)
    assert np.median(gaps) > 1e-3
    assert sim.frame_t[-1] <= imu_t[-1]


def test_rendered_checkerboard_corners_match_projection():
    square = 20  # texels per 5 cm square
    board = np.indices((6, 8)).sum(0) % 2 * 200 + 25
    texture = np.kron(board, np.ones((square, square))).astype(np.float32)
    face = Face(
        np.array([-0.2, -0.15, 2.0]),
        np.array([1.0, 0, 0]),
        np.array([0, 1.0, 0]),
        (0.4, 0.3),
        texture,
    )
    renderer = Renderer([face], ambient=1.0)
    # camera off-centre and rotated, so distortion matters
    R = cv2.Rodrigues(np.array([0.05, -0.12, 0.1]))[0]
    world_from_cam = make_pose(R, [0.25, 0.12, 0.1])
    image, depth = renderer.render(CAMERA, world_from_cam)
    corners = np.array(
        [
            [-0.2 + 0.05 * i, -0.15 + 0.05 * j, 2.0]
            for j in range(1, 6)
            for i in range(1, 8)
        ]
    )
    cam_from_world = inverse(world_from_cam)
    uv = project(CAMERA, corners @ cam_from_world[:3, :3].T + cam_from_world[:3, 3])
    found = cv2.cornerSubPix(
        image,
        (uv + 0.8).astype(np.float32).reshape(-1, 1, 2),
        (5, 5),
        (-1, -1),
        (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4),
    ).reshape(-1, 2)
    assert np.abs(found - uv).max() < 0.5
    assert np.isfinite(depth[240, 320]) and 1.5 < depth[240, 320] < 2.5


def test_simulate_cli_writes_loadable_deterministic_sequence(tmp_path):
    args = [
        "--preset",
        "tablet",
        "--set",
        "duration_s=1.0",
        "--set",
        "scene.num_boxes=2",
    ]
    for name in ("a", "b"):
        result = run_cli("simulate", str(tmp_path / name), *args, "--seed", "3")
        assert result.returncode == 0, result.stderr
        assert "wrote" in result.stdout
    seq = load_sequence(tmp_path / "a")
    assert len(seq.images) == 1 and len(seq.images[0]) == 30
    assert seq.imu.rate_hz == pytest.approx(48.53, rel=1e-4)
    assert seq.ground_truth is not None and seq.ground_truth.accel_bias is not None

    def digest(root):
        files = sorted((root / "mav0").rglob("*.*"))
        return hashlib.sha256(b"".join(p.read_bytes() for p in files)).hexdigest()

    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    assert not list(tmp_path.glob(".*tmp*"))
    again = run_cli("simulate", str(tmp_path / "a"), *args)
    assert again.returncode == 2 and "--overwrite" in again.stderr


def test_simulate_cli_rejects_bad_config(tmp_path):
    result = run_cli("simulate", str(tmp_path / "x"), "--set", "camera.rat_hz=3")
    assert result.returncode == 2 and "unknown key 'rat_hz'" in result.stderr
    result = run_cli("simulate", str(tmp_path / "x"), "--preset", "nope")
    assert result.returncode == 2 and "tablet" in result.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("preset", sim_presets())
def test_every_shipped_preset_builds_its_config(preset):
    """The presets load through the same layering as `mobivio simulate` (the euroc
    preset names ../shared/data, outside configs/sim: shipped presets may; a user's
    file may not, tests/test_bad_input.py)."""
    from backend.stages import simulator_config
    from frontend.sim.simulate import MotionSource

    conf = simulator_config(preset)
    if conf.motion.source is MotionSource.FILE:
        assert Path(conf.motion.trajectory_path).is_absolute()
