"""`mobivio imu characterize SEQUENCE`: the noise model of an IMU from a moving
recording with a trajectory (ground truth, or a run's own estimate), plus the
reference study's static procedure on the rest the recording holds (issue 41).

The motion estimate is `noise_from_motion.estimate_noise_from_motion`. A rest
segment (trajectory speed below `rest_max_speed_m_s` for at least `rest_min_s`) is
analysed exactly as a static log (`frontend.imu_noise.characterize`: per-sample
sigma with the drift removed, covariance, PSD, Allan): that is the study's A and
Omega, and it is compared with the motion estimate. Both are densities at
different time scales: the per-sample sigma counts every frequency up to Nyquist
(rotor vibration at 10-50 Hz included), the windows see the level below ~1/L; so
the rest's Allan deviation at the windows' time scale (`rest_tau_s`) is reported
beside it.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np

from frontend.config_ranges import DAY_S, nonneg, pos, ranged
from frontend.datasets.imu_log import ImuLog, LogFormat
from frontend.imu_noise.allan import overlapping_adev
from frontend.imu_noise.characterize import (
    CharacterizeConfig,
    NoiseCharacterization,
    characterize,
)
from frontend.imu_noise.in_motion import MotionSpectrumNoise, noise_in_motion
from frontend.noise import ImuNoiseModel
from frontend.types import ImuSamples, Sequence, Trajectory

from .noise_estimation import MotionNoiseConfig
from .noise_from_motion import MotionNoiseResult, estimate_noise_from_motion

logger = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class MotionCharacterizeConfig:
    """What `mobivio imu characterize SEQUENCE --set` reaches."""

    motion: MotionNoiseConfig = field(default_factory=MotionNoiseConfig)
    """Windows, blocks and fit of the estimate from motion."""
    static: CharacterizeConfig = field(
        default_factory=lambda: CharacterizeConfig(block_size=200)
    )
    """The static procedure on the rest segment (as `imu characterize LOG`)."""
    rest_max_speed_m_s: float = ranged(0.02, nonneg(1000))
    """The trajectory is at rest below this speed, m/s (EuRoC's vehicle on the floor
    moves ~2 cm in 4 s with its rotors on)."""
    rest_margin_s: float = ranged(0.5, nonneg(DAY_S))
    """Cut from each end of the rest (start-up, take-off), seconds."""
    rest_min_s: float = ranged(2.0, pos(DAY_S))
    """Shorter rests are not used, seconds."""
    rest_tau_s: float = ranged(0.25, pos(DAY_S))
    """Averaging time at which the rest's Allan deviation is read as a density (the
    shortest estimation window), seconds."""


@dataclass(frozen=True)
class RestSegment:
    """The study's procedure on the recording's rest."""

    interval: tuple[float, float]  # seconds
    log: ImuLog
    result: NoiseCharacterization
    density_at_tau: np.ndarray  # (6,) accel xyz, gyro xyz: adev(tau) sqrt(tau)
    tau_s: float

    @property
    def density_per_sample(self) -> np.ndarray:
        """(6,) accel xyz, gyro xyz: the study's per-sample sigma / sqrt(rate)."""
        sig = self.result.white_sigma()  # gyro xyz, accel xyz
        return np.r_[sig[3:], sig[:3]] / np.sqrt(self.result.rate_hz)

    def noise_model(self, walks_from: ImuNoiseModel, name: str) -> ImuNoiseModel:
        """The rest's A and Omega (full covariances) with the random walks of
        `walks_from` (a few seconds of rest cannot show them)."""
        model = self.result.noise_model(name)
        return dataclasses.replace(
            model,
            accel_random_walk=walks_from.accel_random_walk,
            gyro_random_walk=walks_from.gyro_random_walk,
            accel_turn_on_bias=walks_from.accel_turn_on_bias,
            gyro_turn_on_bias=walks_from.gyro_turn_on_bias,
        )


@dataclass(frozen=True)
class MotionCharacterization:
    """Everything `imu characterize SEQUENCE` found."""

    config: MotionCharacterizeConfig
    sequence: Sequence
    trajectory_source: str  # "ground truth" or the run folder
    estimate: MotionNoiseResult
    rest: RestSegment | None
    reference: ImuNoiseModel | None  # a device file to compare with (--reference)
    # the spectrum's floor over the flight, what `noise.adapt` would read (None: too
    # short a flight for a spectrum)
    spectrum: MotionSpectrumNoise | None = None


def find_rest(
    traj: Trajectory, imu: ImuSamples, conf: MotionCharacterizeConfig
) -> tuple[float, float] | None:
    """The longest stretch where the trajectory's speed stays below
    `rest_max_speed_m_s`, less `rest_margin_s` at each end and inside the IMU; None
    when none lasts `rest_min_s`."""
    if traj.velocity is None:
        return None
    still = np.linalg.norm(traj.velocity, axis=1) < conf.rest_max_speed_m_s
    t = traj.timestamps
    best: tuple[float, float] | None = None
    i = 0
    while i < len(t):
        if not still[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(t) and still[j + 1]:
            j += 1
        lo = max(float(t[i]), float(imu.timestamps[0])) + conf.rest_margin_s
        hi = min(float(t[j]), float(imu.timestamps[-1])) - conf.rest_margin_s
        if hi - lo >= conf.rest_min_s and (best is None or hi - lo > best[1] - best[0]):
            best = (lo, hi)
        i = j + 1
    return best


def rest_segment(
    seq: Sequence, interval: tuple[float, float], conf: MotionCharacterizeConfig
) -> RestSegment:
    """The static procedure on `interval` of the sequence's IMU."""
    samples = seq.imu.slice(*interval)
    log = ImuLog(
        path=seq.root,
        samples=samples,
        format=LogFormat.EUROC,
        units="SI (read with the sequence)",
        notes=(
            f"rest segment {interval[0] - seq.imu.timestamps[0]:.2f}-"
            f"{interval[1] - seq.imu.timestamps[0]:.2f} s of the recording",
        ),
    )
    result = characterize(conf.static, log)
    rate = samples.rate_hz
    m = np.array([max(1, int(round(conf.rest_tau_s * rate)))])
    tau = float(m[0] / rate)
    dens = [
        overlapping_adev(d - d.mean(0), 1 / rate, m).adev[0] * np.sqrt(tau)
        for d in (samples.accel, samples.gyro)
    ]
    return RestSegment(interval, log, result, np.concatenate(dens), tau)


def characterize_motion(
    conf: MotionCharacterizeConfig,
    seq: Sequence,
    base: ImuNoiseModel,
    trajectory: Trajectory | None = None,
    trajectory_source: str = "ground truth",
    reference: ImuNoiseModel | None = None,
    name: str = "",
) -> MotionCharacterization:
    """The estimate from motion along `trajectory` (default the ground truth) and
    the study's procedure on the rest the trajectory shows, if any."""
    estimate = estimate_noise_from_motion(
        seq, base, conf.motion, trajectory=trajectory, name=name
    )
    traj = trajectory if trajectory is not None else seq.ground_truth
    assert traj is not None
    interval = find_rest(traj, seq.imu, conf)
    rest = None
    if interval is None:
        logger.info("%s: no rest of %g s in the trajectory", seq.root, conf.rest_min_s)
    else:
        rest = rest_segment(seq, interval, conf)
    try:
        spectrum = noise_in_motion(
            seq.imu, t0=estimate.flight[0], t1=estimate.flight[1]
        )
    except ValueError as e:
        logger.info("%s: no spectrum floor (%s)", seq.root, e)
        spectrum = None
    return MotionCharacterization(
        conf, seq, trajectory_source, estimate, rest, reference, spectrum
    )
