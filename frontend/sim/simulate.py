"""`mobivio simulate`: a complete ASL sequence with exact ground truth."""

from __future__ import annotations

import logging
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm

from ..config import StrEnum, dump_yaml
from ..config_ranges import DAY_S, SEED, between, nonneg, pos, ranged
from ..datasets import euroc
from ..datasets.atomic import atomic_dir
from ..datasets.device import save_device
from ..datasets.euroc_write import write_png
from ..errors import InputError
from ..geometry import make_pose
from ..noise import ImuNoiseModel
from ..types import CameraCalibration, CameraModel, DistortionModel, Trajectory
from .camera_effects import CameraEffectsConfig, exposure_times, perturbed, photometric
from .handheld import HandheldConfig, handheld_motion
from .imu import SimulatedImu, simulate_imu
from .motion import SplineMotion, motion_from_poses
from .recorded import Recording, check_orientation, fit_loss, read_recording, replay
from .scene import Renderer, SceneConfig, add_sensor_noise, build_room

logger = logging.getLogger(__name__)

# Android device axes (x right, y up, z out of the screen) vs the rear camera (OpenCV)
TABLET_BODY_FROM_CAM = (
    1.0,
    0,
    0,
    0.05,
    0,
    -1.0,
    0,
    0.03,
    0,
    0,
    -1.0,
    0.0,
    0,
    0,
    0,
    1.0,
)


class MotionSource(StrEnum):
    HANDHELD = "handheld"
    FILE = "file"


class ImuSource(StrEnum):
    SIMULATED = "simulated"
    RECORDED = "recorded"


@dataclass(frozen=True, kw_only=True)
class MotionConfig:
    source: MotionSource = MotionSource.HANDHELD
    """`handheld` (procedural) or `file` (a real trajectory, smoothed)."""
    trajectory_path: str = ""
    """TUM `.txt` or EuRoC ground-truth `.csv`, for source `file` (relative: to the
    config)."""
    start_s: float = ranged(0.0, nonneg(DAY_S))
    """Seconds into the trajectory file where the sequence starts."""
    smoothing_s: float = ranged(0.1, nonneg(60))
    """Gaussian smoothing of the file trajectory, seconds (realistic accelerations)."""
    handheld: HandheldConfig = field(default_factory=HandheldConfig)
    """Procedural hand-held motion, for source `handheld`."""


@dataclass(frozen=True, kw_only=True)
class ImuSimConfig:
    source: ImuSource = ImuSource.SIMULATED
    """`simulated` (from the motion and `device`) or `recorded` (the samples of
    `recording_path`, replayed on the ground truth of motion source `file`)."""
    recording_path: str = ""
    """EuRoC `imu0/data.csv` for source `recorded`, on the trajectory file's clock,
    with the device's datasheet noise in the `sensor.yaml` beside it (written as the
    sequence's `sensor.yaml`). Relative: to the working directory."""
    replay_knot_rate_hz: float = ranged(50.0, pos(1000))
    """Knot rate of the spline through the ground truth for source `recorded` (at
    most the ground truth's own rate), Hz. On EuRoC's 200 Hz ground truth 50 Hz
    leaves the residual below the vibration within 15 % of 100 Hz's and less at the
    full rate; finer knots than the samples add spurious acceleration
    (docs/log/2026-12-25-real-imu.md)."""
    device: str = "asus_tf201"
    """Device noise file: a name in configs/devices or a path (source
    `simulated`)."""
    rate_hz: float | None = ranged(None, pos(10_000))
    """IMU sample rate, Hz; default: the device's rate."""
    use_noise: bool = True
    """False gives exact (noise- and bias-free) measurements."""


@dataclass(frozen=True, kw_only=True)
class CameraSimConfig:
    rate_hz: float = ranged(30.0, pos(1000))
    """Frame rate, Hz."""
    width: int = ranged(640, between(16, 8192))
    """Image width, pixels."""
    height: int = ranged(480, between(16, 8192))
    """Image height, pixels."""
    intrinsics: tuple[float, ...] = ranged(
        (500.0, 500.0, 319.5, 239.5), between(-1e5, 1e5), lengths=(4,)
    )
    """fx, fy, cx, cy in pixels."""
    distortion_coeffs: tuple[float, ...] = ranged(
        (-0.25, 0.07, 2e-4, 2e-5), between(-10, 10)
    )
    """Radial-tangential k1, k2, p1, p2."""
    body_from_cam: tuple[float, ...] = ranged(TABLET_BODY_FROM_CAM, between(-1e3, 1e3))
    """Row-major 4x4 pose of cam0 in the body (IMU) frame, metres."""
    stereo: bool = False
    """Also render cam1."""
    body_from_cam1: tuple[float, ...] | None = ranged(None, between(-1e3, 1e3))
    """Row-major 4x4 pose of cam1; default: cam0 shifted by `baseline_m` along its x."""
    baseline_m: float = ranged(0.11, pos(100))
    """Stereo baseline when `body_from_cam1` is not given, metres."""
    time_offset_s: float = ranged(0.0123, between(-1, 1))
    """Time of the first frame after the first IMU sample, seconds."""
    render: bool = True
    """False writes only the image lists and calibration (fast tests)."""
    effects: CameraEffectsConfig = field(default_factory=CameraEffectsConfig)
    """Phone-grade effects: rolling shutter, blur, auto exposure, clock offset,
    calibration error (all off by default)."""


@dataclass(frozen=True, kw_only=True)
class SimulatorConfig:
    duration_s: float = ranged(20.0, pos(3600))
    """Sequence length, seconds."""
    seed: int = ranged(0, SEED)
    """Seed of every random draw (motion, scene, noise)."""
    start_time_ns: int = ranged(1_700_000_000_000_000_000, between(0, 2**62))
    """Absolute time of the first IMU sample, nanoseconds."""
    motion: MotionConfig = field(default_factory=MotionConfig)
    imu: ImuSimConfig = field(default_factory=ImuSimConfig)
    camera: CameraSimConfig = field(default_factory=CameraSimConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)


@dataclass(frozen=True)
class Simulation:
    """What the simulator produced, before rendering (times relative to the start)."""

    motion: SplineMotion
    imu: SimulatedImu
    imu_ns: np.ndarray  # (N,) int64 absolute stamps
    frame_t: np.ndarray  # (F,) float64 relative seconds, true (IMU clock)
    frame_ns: np.ndarray  # (F,) int64 absolute stamps as written (camera clock)
    cameras: tuple[CameraCalibration, ...]  # as rendered (the truth)
    room_size_m: np.ndarray  # (3,)
    ground_truth: Trajectory  # at IMU times, absolute seconds, with biases
    written_cameras: tuple[CameraCalibration, ...]  # calibration as written (perturbed)
    gain: np.ndarray  # (F,) auto-exposure gain per frame
    offset: np.ndarray  # (F,) auto-exposure offset per frame, grey levels
    stated_noise: ImuNoiseModel | None = None
    """The noise `sensor.yaml` states when it is not the simulation's (a recorded
    IMU: its datasheet; no `device.yaml` is written then)."""
    fit_loss: dict | None = None
    """A recorded IMU against the spline's motion (`recorded.fit_loss`)."""


def _pose16(values: tuple[float, ...], name: str) -> np.ndarray:
    if len(values) != 16:
        raise InputError(
            f"camera.{name} needs 16 numbers (row-major 4x4), got {len(values)}"
        )
    return np.asarray(values, float).reshape(4, 4)


def _cameras(conf: CameraSimConfig) -> tuple[CameraCalibration, ...]:
    model = CameraModel.from_intrinsics(
        conf.width,
        conf.height,
        list(conf.intrinsics),
        DistortionModel.RADTAN,
        list(conf.distortion_coeffs),
    )
    body_from_cam0 = _pose16(conf.body_from_cam, "body_from_cam")
    cams = [CameraCalibration("cam0", model, body_from_cam0, conf.rate_hz)]
    if conf.stereo:
        if conf.body_from_cam1 is not None:
            body_from_cam1 = _pose16(conf.body_from_cam1, "body_from_cam1")
        else:
            body_from_cam1 = body_from_cam0 @ make_pose(
                np.eye(3), np.array([conf.baseline_m, 0.0, 0.0])
            )
        cams.append(CameraCalibration("cam1", model, body_from_cam1, conf.rate_hz))
    return tuple(cams)


def _file_motion(
    conf: MotionConfig,
    duration_s: float,
    trajectory: Trajectory,
    knot_rate_hz: float = 100.0,
) -> SplineMotion:
    t0 = trajectory.timestamps[0] + conf.start_s - 1.0  # 1 s margin on both ends
    t1 = t0 + duration_s + 2.0
    if t0 < trajectory.timestamps[0] or t1 > trajectory.timestamps[-1]:
        span = trajectory.timestamps[-1] - trajectory.timestamps[0]
        raise InputError(
            f"{conf.trajectory_path}: needs"
            f" {conf.start_s - 1.0:.1f}..{conf.start_s + duration_s + 1:.1f}"
            f" s but the trajectory spans 0..{span:.1f} s; lower duration_s or"
            " motion.start_s"
        )
    keep = (trajectory.timestamps >= t0 - 0.5) & (trajectory.timestamps <= t1 + 0.5)
    motion = motion_from_poses(
        trajectory.timestamps[keep],
        trajectory.world_from_body[keep],
        conf.smoothing_s,
        knot_rate_hz,
    )
    # the spline's clock starts at the first kept sample; sequence time 0 is t0 + 1 s
    return motion.moved(t0 + 1.0 - trajectory.timestamps[keep][0])


def _recording(conf: SimulatorConfig, trajectory: Trajectory | None) -> Recording:
    """The recording of source `recorded`, with what the replay needs checked."""
    if conf.motion.source is not MotionSource.FILE or trajectory is None:
        raise InputError(
            f"imu.source is 'recorded' but motion.source is '{conf.motion.source}'"
            " without a trajectory: set motion.source=file and"
            " motion.trajectory_path to the recording's ground truth"
        )
    if not conf.imu.recording_path:
        raise InputError(
            "imu.source is 'recorded' but imu.recording_path is not set; pass --set"
            " imu.recording_path=FILE (an EuRoC imu0/data.csv)"
        )
    check_orientation(trajectory, conf.motion.trajectory_path)
    if conf.motion.smoothing_s > 0:
        logger.warning(
            "imu.source recorded with motion.smoothing_s=%g: the images follow a"
            " smoothed ground truth the recorded IMU did not; set"
            " motion.smoothing_s=0",
            conf.motion.smoothing_s,
        )
    return read_recording(Path(conf.imu.recording_path))


def _knot_rate(conf: ImuSimConfig, trajectory: Trajectory) -> float:
    """The replay's knot rate: `replay_knot_rate_hz`, at most the ground truth's."""
    gt_rate = 1.0 / float(np.median(np.diff(trajectory.timestamps)))
    return min(conf.replay_knot_rate_hz, gt_rate)


def _frame_times(conf: CameraSimConfig, duration_s: float) -> np.ndarray:
    num = int(np.floor((duration_s - conf.time_offset_s) * conf.rate_hz)) + 1
    return conf.time_offset_s + np.arange(num) / conf.rate_hz


def simulate(
    conf: SimulatorConfig, noise: ImuNoiseModel, trajectory: Trajectory | None = None
) -> Simulation:
    """Motion, IMU and ground truth (no images). `trajectory` feeds source `file`;
    with `imu.source` recorded the IMU is the recording's and `noise` is unused."""
    rng = np.random.default_rng(conf.seed)
    cameras = _cameras(conf.camera)
    room = np.asarray(conf.scene.room_size_m, float)
    recording = None
    if conf.imu.source is ImuSource.RECORDED:
        recording = _recording(conf, trajectory)
    if conf.motion.source is MotionSource.FILE:
        if trajectory is None:
            raise InputError(
                "motion.source is 'file' but no motion.trajectory_path was given"
            )
        knots = 100.0 if recording is None else _knot_rate(conf.imu, trajectory)
        motion = _file_motion(conf.motion, conf.duration_s, trajectory, knots)
        positions = motion.state(np.linspace(0, conf.duration_s, 500)).world_from_body[
            :, :3, 3
        ]
        lo, hi = positions.min(0) - 1.5, positions.max(0) + 1.5
        lo[2] = min(lo[2], 0.0)  # the room's floor is z = 0
        room = np.maximum(hi - lo, room)
        motion = motion.moved(offset_m=-lo)
    else:
        motion = handheld_motion(
            conf.motion.handheld,
            conf.duration_s,
            room / 2,
            cameras[0].body_from_cam,
            rng,
        )
    loss = None
    biases: tuple[np.ndarray | None, np.ndarray | None]
    if recording is None:
        rate = conf.imu.rate_hz or noise.rate_hz
        imu_t = np.arange(int(np.floor(conf.duration_s * rate)) + 1) / rate
        sim_imu = simulate_imu(motion, imu_t, noise, rng, conf.imu.use_noise)
        imu_ns = conf.start_time_ns + np.round(imu_t * 1e9).astype(np.int64)
        biases = (sim_imu.gyro_bias, sim_imu.accel_bias)
    else:
        assert trajectory is not None
        rep = replay(recording, trajectory, conf.motion.start_s, conf.duration_s)
        imu_t = rep.samples.timestamps
        zero = np.zeros_like(rep.samples.gyro)
        sim_imu = SimulatedImu(
            rep.samples,
            zero if rep.gyro_bias is None else rep.gyro_bias,
            zero if rep.accel_bias is None else rep.accel_bias,
        )
        imu_ns = conf.start_time_ns + rep.rel_ns  # the recorded stamps, moved
        biases = (rep.gyro_bias, rep.accel_bias)
        loss = fit_loss(motion, rep)
    frame_t = _frame_times(conf.camera, conf.duration_s)
    frame_t = frame_t[frame_t <= imu_t[-1]]
    effects = conf.camera.effects
    # the camera clock: t_cam = t_imu - td (Kalibr's sign)
    frame_ns = conf.start_time_ns + np.round((frame_t - effects.td_s) * 1e9).astype(
        np.int64
    )
    state = motion.state(imu_t)
    truth = Trajectory(imu_ns * 1e-9, state.world_from_body, state.velocity, *biases)
    effects_rng = np.random.default_rng([conf.seed, 11])
    written = tuple(perturbed(c, effects, effects_rng) for c in cameras)
    gain, offset = photometric(frame_t, effects.auto_exposure, effects_rng)
    return Simulation(
        motion,
        sim_imu,
        imu_ns,
        frame_t,
        frame_ns,
        cameras,
        room,
        truth,
        written,
        gain,
        offset,
        None if recording is None else recording.noise,
        loss,
    )


def scene_faces(conf: SimulatorConfig, ground_truth: Trajectory) -> list:
    """The rendered room of a simulation (deterministic given the config and truth)."""
    keep_clear = ground_truth.positions[:: max(1, len(ground_truth) // 400)]
    return build_room(conf.scene, np.random.default_rng([conf.seed, 7]), keep_clear)


def _frames_world_from_cam(sim: Simulation, cam: CameraCalibration) -> np.ndarray:
    return sim.motion.state(sim.frame_t).world_from_body @ cam.body_from_cam


def _render_one(
    renderer: Renderer,
    conf: SimulatorConfig,
    sim: Simulation,
    cam: CameraCalibration,
    j: int,
    world_from_cam: np.ndarray,
) -> np.ndarray:
    """One frame: the pose at its time, or rolling shutter rows and blur samples."""
    effects = conf.camera.effects
    if effects.readout_s == 0 and effects.exposure_s == 0:
        return renderer.render(cam.model, world_from_cam)[0]
    times = exposure_times(sim.frame_t[j], cam.model.height, effects)
    poses = sim.motion.state(times.ravel()).world_from_body @ cam.body_from_cam
    poses = poses.reshape(times.shape + (4, 4))
    renders = [
        renderer.render(cam.model, p if effects.readout_s > 0 else p[0])[0]
        for p in poses
    ]
    return np.mean(renders, axis=0)


def render_frames(
    conf: SimulatorConfig, sim: Simulation, out_dir: Path, renderer: Renderer
) -> float:
    """Render and write every frame of every camera; returns seconds spent."""
    start = time.perf_counter()
    jobs = []
    frame_ns = sim.frame_ns if conf.camera.render else sim.frame_ns[:0]  # IMU-only
    for cam_idx, cam in enumerate(sim.cameras):
        paths = euroc.write_image_list(euroc.asl_dir(out_dir) / cam.name, frame_ns)
        poses = _frames_world_from_cam(sim, cam)
        jobs += [(cam_idx, j, cam, poses[j], p) for j, p in enumerate(paths)]
    if not conf.camera.render:
        return 0.0

    def finish(intensity: np.ndarray, cam_idx: int, j: int, path: Path) -> None:
        rng = np.random.default_rng([conf.seed, cam_idx, j])  # per image: order-free
        intensity = sim.gain[j] * intensity + sim.offset[j]  # auto exposure
        image = add_sensor_noise(intensity, conf.scene.image_noise_sigma, rng)
        write_png(path, image)

    # ray casting runs in this thread while noise and PNG encoding overlap in another
    with ThreadPoolExecutor(max_workers=1) as pool:
        pending = []
        for cam_idx, j, cam, world_from_cam, path in tqdm(
            jobs, desc="render", unit="img", disable=None, leave=False
        ):
            intensity = _render_one(renderer, conf, sim, cam, j, world_from_cam)
            pending.append(pool.submit(finish, intensity, cam_idx, j, path))
            if len(pending) > 8:
                pending.pop(0).result()
        for future in pending:
            future.result()
    return time.perf_counter() - start


def write_sequence(
    out_dir: Path, conf: SimulatorConfig, sim: Simulation, noise: ImuNoiseModel
) -> dict[str, float]:
    """Write the ASL folder atomically: built beside `out_dir`, renamed when
    complete."""
    with atomic_dir(Path(out_dir)) as tmp:
        asl = euroc.asl_dir(tmp)
        euroc.write_imu(asl / "imu0" / "data.csv", sim.imu.samples, sim.imu_ns)
        rate = sim.imu.samples.rate_hz
        model = (sim.stated_noise or noise).at_rate(rate)

        def rms(values: np.ndarray) -> float:
            return float(np.sqrt(np.mean(values**2)))

        euroc.write_imu_yaml(
            asl / "imu0" / "sensor.yaml",
            rate,
            {
                "gyroscope_noise_density": rms(model.gyro_density),
                "gyroscope_random_walk": rms(model.gyro_random_walk),
                "accelerometer_noise_density": rms(model.accel_density),
                "accelerometer_random_walk": rms(model.accel_random_walk),
            },
        )
        # a phone states its shutter (Android's SENSOR_ROLLING_SHUTTER_SKEW, the
        # stamp convention, SENSOR_EXPOSURE_TIME); the clock offset it does not know
        effects = conf.camera.effects
        shutter = effects.shutter() if effects.readout_s > 0 else None
        for cam in sim.written_cameras:  # what a user would have: perturbed
            euroc.write_camera_yaml(
                asl / cam.name / "sensor.yaml", replace(cam, shutter=shutter)
            )
        if conf.camera.effects.auto_exposure.enabled:
            rows = [
                f"{ns},{g:.6f},{o:.4f}"
                for ns, g, o in zip(sim.frame_ns, sim.gain, sim.offset, strict=True)
            ]
            (asl / "cam0" / "photometric.csv").write_text(
                "#timestamp [ns],gain,offset\n" + "\n".join(rows) + "\n"
            )
        euroc.write_ground_truth(
            asl / "state_groundtruth_estimate0" / "data.csv",
            sim.ground_truth,
            sim.imu_ns,
        )
        (asl / "body.yaml").write_text("%YAML:1.0\ncomment: mobivio simulation\n")
        # the resolved config, with the room as built (it grows around file
        # trajectories)
        room = tuple(float(x) for x in sim.room_size_m)
        conf = replace(conf, scene=replace(conf.scene, room_size_m=room))
        (tmp / "simulation.yaml").write_text(dump_yaml(conf), encoding="utf-8")
        if sim.stated_noise is None:  # a recording: the reader takes sensor.yaml
            save_device(
                tmp / "device.yaml", model, header="IMU noise used by the simulation"
            )
        if sim.fit_loss is not None:
            (tmp / "recorded_imu.yaml").write_text(
                "# the recorded IMU against the spline through the ground truth\n"
                + yaml.safe_dump(sim.fit_loss, sort_keys=False),
                encoding="utf-8",
            )
        faces = scene_faces(conf, sim.ground_truth)
        render_s = render_frames(conf, sim, tmp, Renderer(faces, conf.scene.ambient))
    return {
        "render_s": render_s,
        "num_frames": float(len(sim.frame_t) * len(sim.cameras)),
    }
