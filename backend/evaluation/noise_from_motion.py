"""The whole procedure of noise from motion (issue 41): blocks estimated on and held
out, the two stages of `noise_estimation.py` alternated until they settle, and the
held-out check with `imu consistency`'s two-sided NEES band."""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, replace

import numpy as np

from frontend.errors import InputError
from frontend.noise import ImuNoiseModel
from frontend.types import Sequence, Trajectory

from ..vio.noise_model import NoiseConfig, preintegration_params
from .consistency import flight_interval, mean_nees_band, verdict, window_nees
from .noise_estimation import (
    MotionNoiseConfig,
    VarianceFit,
    _snap,
    estimation_windows,
    fit_variances,
    model_from_variances,
    model_variances,
    tiled_windows,
    trajectory_variances,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class LengthCheck:
    """The held-out consistency of one window length under the estimated model."""

    length_s: float
    num_windows: int
    n_eff: int
    mean_nees: tuple[float, float]  # position, rotation
    band: tuple[float, float]  # 99.73 % band of the mean of n_eff windows, 3 dof
    verdicts: tuple[str, str]  # position, rotation

    @property
    def trusted(self) -> bool:
        return self.verdicts == ("consistent", "consistent")


@dataclass(frozen=True)
class MotionNoiseResult:
    """What `estimate_noise_from_motion` found."""

    model: ImuNoiseModel
    base: ImuNoiseModel
    white: VarianceFit
    walk: VarianceFit | None
    per_length: dict[float, VarianceFit]  # white fit on each length alone
    checks: list[LengthCheck]
    estimate_blocks: list[tuple[float, float]]
    check_blocks: list[tuple[float, float]]
    flight: tuple[float, float]

    @property
    def trusted_windows_s(self) -> tuple[float, ...]:
        return tuple(c.length_s for c in self.checks if c.trusted)


def blocks_of(
    flight: tuple[float, float], conf: MotionNoiseConfig
) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    """(estimation blocks, held-out blocks), alternating, inside the flight's
    margins."""
    lo = flight[0] + conf.consistency.margin_s
    hi = flight[1] - conf.consistency.margin_s
    n = int(np.floor((hi - lo) / conf.block_s))
    if n < 2:
        raise InputError(
            f"the flight ({hi - lo:.1f} s inside its margins) holds fewer than two"
            f" blocks of {conf.block_s:g} s: lower motion.block_s"
        )
    edges = lo + conf.block_s * np.arange(n + 1)
    blocks = [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return blocks[0::2], blocks[1::2]


def held_out_check(
    seq: Sequence,
    conf: MotionNoiseConfig,
    model: ImuNoiseModel,
    blocks: list[tuple[float, float]],
) -> list[LengthCheck]:
    """Two-sided NEES verdicts of `model` on windows inside `blocks` only, starts
    every `spacing_s`: `imu consistency`'s windows, band and verdict
    (`consistency.window_nees` with `random_walk` on: the covariance is the whole
    model's, white noise and bias random walks, plus the bounded trajectory error
    `consistency.gt_*`)."""
    gt = seq.ground_truth
    assert gt is not None
    params = preintegration_params(NoiseConfig(), model)
    c = replace(conf.consistency, random_walk=True)
    checks = []
    for L in sorted(conf.check_windows_s):
        starts = sorted(
            {
                _snap(gt.timestamps, s)
                for lo, hi in blocks
                for s in np.arange(lo, hi - L + 1e-9, conf.spacing_s)
            }
        )
        starts = [
            s
            for s in starts
            if any(lo <= s and s + L <= hi + 1e-6 for lo, hi in blocks)
        ]
        if len(starts) < 3:
            logger.warning("held-out check: fewer than 3 windows of %g s; left out", L)
            continue
        wn = window_nees(c, params, seq, L, np.array(starts))
        means = wn.nees()[:, :2].mean(0)
        band = mean_nees_band(3, wn.n_eff)
        checks.append(
            LengthCheck(
                L,
                len(starts),
                wn.n_eff,
                (float(means[0]), float(means[1])),
                band,
                (verdict(float(means[0]), band), verdict(float(means[1]), band)),
            )
        )
    return checks


def estimate_noise_from_motion(
    seq: Sequence,
    base: ImuNoiseModel,
    conf: MotionNoiseConfig | None = None,
    trajectory: Trajectory | None = None,
    name: str = "",
) -> MotionNoiseResult:
    """Per-axis white-noise densities and bias random walks of `seq`'s IMU from the
    windows along `trajectory` (default the sequence's ground truth; it needs
    velocities and biases), with 95 % intervals and the held-out check. `base`
    supplies the rate, the turn-on biases, the start of the fit and the random walks
    when `walk_windows_s` is empty."""
    conf = conf or MotionNoiseConfig()
    if trajectory is not None:
        seq = dataclasses.replace(seq, ground_truth=trajectory)
    gt = seq.ground_truth
    if gt is None or gt.position_only or gt.velocity is None:
        raise InputError(
            f"{seq.root}: noise from motion needs a trajectory with full poses and"
            " velocities (ground truth, or an estimate)"
        )
    if gt.gyro_bias is None or gt.accel_bias is None:
        logger.warning(
            "%s: the trajectory has no IMU biases; windows use zero biases", seq.root
        )
    longest = max((*conf.white_windows_s, *conf.walk_windows_s))
    if conf.block_s + 1e-9 < longest:
        raise InputError(
            f"motion.block_s {conf.block_s:g} s is shorter than the longest"
            f" estimation window ({longest:g} s)"
        )
    rate = seq.imu.rate_hz
    base = base.at_rate(rate) if abs(base.rate_hz - rate) > 1e-6 * rate else base
    flight = flight_interval(gt, conf.consistency)
    est_blocks, check_blocks = blocks_of(flight, conf)
    params = preintegration_params(NoiseConfig(), base)
    theta0 = np.concatenate(
        [model_variances(base), trajectory_variances(conf.consistency)]
    )
    theta0[6:] = np.maximum(theta0[6:], 1e-14)  # a component at 0 cannot move

    starts, lens, clus = tiled_windows(
        est_blocks, tuple(sorted(conf.white_windows_s)), gt.timestamps
    )
    ws = estimation_windows(seq, conf, params, starts, lens, clus)
    wl = None
    if conf.walk_windows_s:
        s2, l2, c2 = tiled_windows(
            est_blocks, tuple(sorted(conf.walk_windows_s)), gt.timestamps
        )
        if len(s2) >= 3:
            wl = estimation_windows(seq, conf, params, s2, l2, c2)
        else:
            logger.warning("too few random-walk windows; random walks from the base")
    theta = theta0.copy()
    walk = None
    # block-coordinate: white noise on the short windows with the walks held, then
    # the walks on the long ones with the white noise held, until neither moves
    for _ in range(conf.alternations):
        before = theta.copy()
        white = fit_variances(ws, np.arange(6), theta, conf.max_iterations)
        theta[:6] = white.variance
        if wl is None:
            break
        walk = fit_variances(wl, np.arange(6, 12), theta, conf.max_iterations)
        theta[6:12] = np.maximum(walk.variance, 1e-14)
        if np.max(np.abs(np.log(theta[:12] / before[:12]))) < 1e-3:
            break
    if wl is None:
        theta[6:12] = model_variances(base)[6:]
    per_length = {
        float(L): fit_variances(
            ws.subset(ws.length_s == L), np.arange(6), theta, conf.max_iterations
        )
        for L in sorted(set(lens.tolist()))
    }
    model = model_from_variances(
        base, theta[:12], name or f"estimated from motion ({seq.name})"
    )
    checks = held_out_check(seq, conf, model, check_blocks)
    return MotionNoiseResult(
        model,
        base,
        white,
        walk,
        per_length,
        checks,
        est_blocks,
        check_blocks,
        flight,
    )
