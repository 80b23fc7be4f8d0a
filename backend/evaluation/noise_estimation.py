"""IMU noise from a moving recording with a trajectory: variance components of short
preintegration windows (issue 41, item 1).

The windows are those of `consistency.py`: from the trajectory's state at t0 with its
biases, GTSAM preintegrates the IMU to t0 + L and the error r = [phi, e_p] (rotation,
position) against the trajectory at t0 + L is formed there (`consistency._window`).
For fixed biases GTSAM's covariance propagation is linear in the noise variances, so

    Cov(r) = sum_k theta_k S_k + G

with theta = the squared continuous densities per axis (accelerometer x, y, z,
gyroscope x, y, z; then the bias random walks), S_k the window's covariance for a
unit value of component k alone (one GTSAM preintegration per component, mapped to r
exactly as `consistency._window` maps `preintMeasCov`) and G the trajectory's own
error (the bounded `ConsistencyConfig.gt_*` sigmas: reused, not fitted). theta is the
maximum-likelihood estimate of r_w ~ N(0, C_w(theta)) over the windows (Fisher
scoring = iterated variance-component estimation), its confidence intervals from the
sandwich covariance F^-1 J F^-1 (F the Fisher information, J the outer product of the
score summed over independent clusters of windows): robust to heavy tails and to the
windows of several lengths sharing samples.

Two stages: the white-noise densities from short windows (`white_windows_s`, random
walks held at the base model's, negligible there), then the random walks from long
windows (`walk_windows_s`) with the white noise held at stage 1's. The recording's
flight is cut into blocks of `block_s`, alternately used to estimate and held out:
the estimated model is checked by the two-sided NEES band of `consistency.py` on the
held-out windows only (`check`), and the window lengths it passes in both position
and rotation are the ones it is trusted at.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field, replace

import gtsam
import numpy as np

from frontend.errors import InputError
from frontend.noise import ImuNoiseModel
from frontend.types import Sequence, Trajectory

from ..vio.noise_model import NoiseConfig, preintegration_params
from ..vio.preintegration import preintegrate
from .consistency import (
    ConsistencyConfig,
    WindowNees,
    _window,
    flight_interval,
    mean_nees_band,
    right_jacobian_so3,
    verdict,
    window_nees,
)

logger = logging.getLogger(__name__)

WHITE = ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")
WALK = ("accel_rw_x", "accel_rw_y", "accel_rw_z", "gyro_rw_x", "gyro_rw_y", "gyro_rw_z")
COMPONENTS = WHITE + WALK
Z95 = 1.959963984540054


@dataclass(frozen=True, kw_only=True)
class MotionNoiseConfig:
    """Windows, blocks and fit of `estimate_noise_from_motion`."""

    white_windows_s: tuple[float, ...] = (0.25, 0.5)
    """Window lengths the white-noise densities are estimated on, seconds."""
    walk_windows_s: tuple[float, ...] = (2.0, 5.0)
    """Window lengths the bias random walks are estimated on (white noise fixed);
    empty: the random walks stay the base model's."""
    check_windows_s: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 5.0)
    """Window lengths of the held-out consistency check, seconds."""
    block_s: float = 10.0
    """The flight is cut into blocks of this length, alternately estimated on and held
    out, seconds (at least the longest window)."""
    spacing_s: float = 1.5
    """Start spacing of the held-out check windows (as `imu consistency`), seconds."""
    sensitivity_substeps: int = 1
    """Preintegration substeps of the per-component covariances (the covariance of
    white noise does not depend on the hold; the mean uses `consistency.substeps`)."""
    max_iterations: int = 100
    """Fisher-scoring iterations."""
    consistency: ConsistencyConfig = field(default_factory=ConsistencyConfig)
    """Flight detection, margins, mean substeps and the trajectory's error model."""


@dataclass(frozen=True)
class EstimationWindows:
    """Windows of one stage with their per-component covariances."""

    length_s: np.ndarray  # (W,)
    starts: np.ndarray  # (W,)
    cluster: np.ndarray  # (W,) int: windows sharing samples share a cluster
    error: np.ndarray  # (W, 6) [phi, e_p]
    cov_gt: np.ndarray  # (W, 6, 6) trajectory error
    sens: np.ndarray  # (W, 12, 6, 6) covariance per unit of each component

    def subset(self, keep: np.ndarray) -> EstimationWindows:
        return EstimationWindows(
            self.length_s[keep],
            self.starts[keep],
            self.cluster[keep],
            self.error[keep],
            self.cov_gt[keep],
            self.sens[keep],
        )


@dataclass(frozen=True)
class VarianceFit:
    """Maximum-likelihood variance components (continuous: (unit/sqrt(Hz))^2)."""

    names: tuple[str, ...]
    variance: np.ndarray  # (K,)
    cov_fisher: np.ndarray  # (K, K) inverse Fisher information
    cov_robust: np.ndarray  # (K, K) sandwich, clustered
    num_windows: int
    num_clusters: int
    iterations: int
    converged: bool

    @property
    def density(self) -> np.ndarray:
        """(K,) sqrt(variance): noise densities / random walks."""
        return np.sqrt(np.maximum(self.variance, 0.0))

    def interval(self, robust: bool = True, z: float = Z95) -> np.ndarray:
        """(K, 2) confidence interval of the densities (delta method on log sigma,
        so it stays positive); `z` 1.96 for 95 %."""
        cov = self.cov_robust if robust else self.cov_fisher
        var = np.maximum(self.variance, 1e-300)
        se_log = 0.5 * np.sqrt(np.maximum(np.diag(cov), 0.0)) / var
        d = self.density
        return np.column_stack([d * np.exp(-z * se_log), d * np.exp(z * se_log)])

    def relative_error(self, robust: bool = True) -> np.ndarray:
        """(K,) standard error of the densities relative to them (se(sigma)/sigma)."""
        cov = self.cov_robust if robust else self.cov_fisher
        var = np.maximum(self.variance, 1e-300)
        return 0.5 * np.sqrt(np.maximum(np.diag(cov), 0.0)) / var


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


# --- per-window covariances per unit component ----------------------------------------


def _unit_params(
    gravity: np.ndarray, component: int
) -> gtsam.PreintegrationCombinedParams:
    p = gtsam.PreintegrationCombinedParams(gravity)
    zero = np.zeros((3, 3))
    mats = [zero.copy() for _ in range(4)]  # accel, gyro, bias acc, bias omega
    mats[component // 3][component % 3, component % 3] = 1.0
    p.setAccelerometerCovariance(mats[0])
    p.setGyroscopeCovariance(mats[1])
    p.setIntegrationCovariance(zero)
    p.setBiasAccCovariance(mats[2])
    p.setBiasOmegaCovariance(mats[3])
    return p


def component_covariances(
    seq: Sequence,
    gravity: np.ndarray,
    t0: float,
    length_s: float,
    bias: gtsam.imuBias.ConstantBias,
    substeps: int = 1,
) -> np.ndarray:
    """(12, 6, 6) covariance of the window error [phi, e_p] for a unit variance of
    each component (`COMPONENTS`) alone: GTSAM's propagation mapped as
    `consistency._window` maps it (J = diag(Jr(theta), I)). White components through
    `PreintegratedImuMeasurements`, random walks through the combined one (the bias at
    t0 known, walking inside the window)."""
    out = np.empty((12, 6, 6))
    J = None
    for k in range(12):
        pim = preintegrate(
            _unit_params(gravity, k),
            seq.imu,
            t0,
            t0 + length_s,
            bias,
            substeps,
            combined=k >= 6,
        )
        if J is None:  # k = 0: PreintegratedImuMeasurements (the combined one in
            # Python has no preintegrated(); zeta is the same for every component)
            assert isinstance(pim, gtsam.PreintegratedImuMeasurements)
            J = np.eye(6)
            J[:3, :3] = right_jacobian_so3(pim.preintegrated()[:3])
        out[k] = J @ pim.preintMeasCov()[:6, :6] @ J.T
    return out


def _bias_at(gt: Trajectory, t: float) -> gtsam.imuBias.ConstantBias:
    from ..vio.initialization import _interpolate_truth

    _, _, bg, ba = _interpolate_truth(gt, t)
    return gtsam.imuBias.ConstantBias(ba, bg)


def _snap(t: np.ndarray, x: float) -> float:
    return float(t[min(int(np.searchsorted(t, x - 1e-9)), len(t) - 1)])


def tiled_windows(
    blocks: list[tuple[float, float]],
    lengths: tuple[float, ...],
    gt_times: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(starts, lengths, cluster) of windows tiling each block: tiles of the longest
    length (a cluster each) split into windows of every length that fit, starts on
    trajectory samples."""
    starts, lens, clusters = [], [], []
    tile = max(lengths)
    c = 0
    for lo, hi in blocks:
        t = lo
        while t + tile <= hi + 1e-9:
            for L in lengths:
                for j in range(int(np.floor(tile / L + 1e-9))):
                    s = _snap(gt_times, t + j * L)
                    if s + L <= hi + 1e-6:
                        starts.append(s)
                        lens.append(L)
                        clusters.append(c)
            c += 1
            t += tile
    return np.array(starts), np.array(lens), np.array(clusters, int)


def estimation_windows(
    seq: Sequence,
    conf: MotionNoiseConfig,
    params: gtsam.PreintegrationCombinedParams,
    starts: np.ndarray,
    lengths: np.ndarray,
    cluster: np.ndarray,
) -> EstimationWindows:
    """Errors, trajectory covariances and unit-component covariances of the windows."""
    gt = seq.ground_truth
    assert gt is not None
    c = conf.consistency
    rows_r, rows_g, rows_s = [], [], []
    for t0, L in zip(starts.tolist(), lengths.tolist(), strict=True):
        r, _, cov_gt = _window(c, params, seq, t0, L)
        rows_r.append(r)
        rows_g.append(cov_gt)
        rows_s.append(
            component_covariances(
                seq,
                params.n_gravity,
                t0,
                L,
                _bias_at(gt, t0),
                conf.sensitivity_substeps,
            )
        )
    return EstimationWindows(
        np.asarray(lengths, float),
        np.asarray(starts, float),
        np.asarray(cluster, int),
        np.array(rows_r).reshape(-1, 6),
        np.array(rows_g).reshape(-1, 6, 6),
        np.array(rows_s).reshape(-1, 12, 6, 6),
    )


# --- maximum likelihood ------------------------------------------------------------


def fit_variances(
    w: EstimationWindows,
    free: np.ndarray,
    theta0: np.ndarray,
    max_iterations: int = 100,
    tol: float = 1e-7,
) -> VarianceFit:
    """Maximum likelihood of the components `free` (indices into COMPONENTS), the
    others held at `theta0`; Fisher scoring from `theta0`, kept positive by halving a
    step that would make a component negative."""
    free = np.asarray(free, int)
    theta = np.array(theta0, float)
    scale = np.maximum(theta[free], 1e-30)
    S = w.sens[:, free] * scale[None, :, None, None]  # relative units: x = theta/scale
    fixed_idx = np.setdiff1d(np.arange(w.sens.shape[1]), free)
    fixed = w.cov_gt + np.einsum("k,wkij->wij", theta[fixed_idx], w.sens[:, fixed_idx])
    x = np.ones(len(free))
    converged = False
    iterations = 0

    def terms(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        C = fixed + np.einsum("k,wkij->wij", x, S)
        Ci = np.linalg.inv(C)
        CiS = np.einsum("wij,wkjl->wkil", Ci, S)
        u = np.einsum("wij,wj->wi", Ci, w.error)
        quad = np.einsum("wi,wkij,wj->wk", u, S, u)
        tr = np.einsum("wkii->wk", CiS)
        Fm = 0.5 * np.einsum("wkij,wlji->kl", CiS, CiS)
        _, logdet = np.linalg.slogdet(C)
        ll = -0.5 * float(np.sum(logdet) + np.einsum("wi,wi->", u, w.error))
        return 0.5 * (quad - tr), Fm, ll

    score_w, F, ll = terms(x)
    for _ in range(max_iterations):
        iterations += 1
        step = np.linalg.solve(F, score_w.sum(0))
        alpha = 1.0
        while np.any(x + alpha * step <= 1e-8 * np.maximum(x, 1e-12)):
            alpha *= 0.5
            if alpha < 1e-6:
                break
        x_new = np.maximum(x + alpha * step, 1e-12)
        new = terms(x_new)
        if new[2] < ll - 1e-9 * abs(ll):  # the quadratic model overshot: damp
            half = np.maximum(x + 0.5 * alpha * step, 1e-12)
            new = terms(half)
            x_new = half
        x, (score_w, F, ll) = x_new, new
        if np.max(np.abs(alpha * step) / np.maximum(x, 1e-12)) < tol:
            converged = True
            break
    Finv = np.linalg.inv(F)
    clusters = np.unique(w.cluster)
    g = np.array([score_w[w.cluster == c].sum(0) for c in clusters])
    robust = Finv @ (g.T @ g) @ Finv
    D = np.diag(scale)
    variance = theta.copy()
    variance[free] = x * scale
    names = tuple(COMPONENTS[i] for i in free)
    return VarianceFit(
        names,
        variance[free],
        D @ Finv @ D,
        D @ robust @ D,
        len(w.error),
        len(clusters),
        iterations,
        converged,
    )


# --- the whole procedure -----------------------------------------------------------


def model_variances(noise: ImuNoiseModel) -> np.ndarray:
    """(12,) COMPONENTS of a device model: squared continuous densities, squared
    random walks."""
    return np.concatenate(
        [
            noise.accel_density**2,
            noise.gyro_density**2,
            noise.accel_random_walk**2,
            noise.gyro_random_walk**2,
        ]
    )


def model_from_variances(
    base: ImuNoiseModel, theta: np.ndarray, name: str
) -> ImuNoiseModel:
    """A device model (at the base's rate, diagonal) with the components `theta`."""
    d = np.sqrt(np.maximum(theta, 0.0))
    return replace(
        base,
        name=name,
        accel_sigma=np.maximum(d[0:3], 1e-12) * np.sqrt(base.rate_hz),
        gyro_sigma=np.maximum(d[3:6], 1e-12) * np.sqrt(base.rate_hz),
        accel_random_walk=d[6:9],
        gyro_random_walk=d[9:12],
        accel_covariance=None,
        gyro_covariance=None,
    )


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
            f" blocks of {conf.block_s:g} s: lower noise_estimation.block_s"
        )
    edges = lo + conf.block_s * np.arange(n + 1)
    blocks = [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
    return blocks[0::2], blocks[1::2]


def held_out_check(
    seq: Sequence,
    conf: MotionNoiseConfig,
    model: ImuNoiseModel,
    blocks: list[tuple[float, float]],
    noise_conf: NoiseConfig | None = None,
) -> tuple[list[LengthCheck], list[WindowNees]]:
    """Two-sided NEES verdicts (`consistency.py`) of `model` on windows inside
    `blocks` only, starts every `spacing_s`."""
    gt = seq.ground_truth
    assert gt is not None
    params = preintegration_params(noise_conf or NoiseConfig(), model)
    checks, windows = [], []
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
        wn = window_nees(conf.consistency, params, seq, L, np.array(starts))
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
        windows.append(wn)
    return checks, windows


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
            f"noise_estimation.block_s {conf.block_s:g} s is shorter than the longest"
            f" estimation window ({longest:g} s)"
        )
    rate = seq.imu.rate_hz
    base = base.at_rate(rate) if abs(base.rate_hz - rate) > 1e-6 * rate else base
    flight = flight_interval(gt, conf.consistency)
    est_blocks, check_blocks = blocks_of(flight, conf)
    params = preintegration_params(NoiseConfig(), base)
    theta0 = model_variances(base)
    theta0[6:] = np.maximum(theta0[6:], 1e-14)

    starts, lens, clus = tiled_windows(
        est_blocks, tuple(sorted(conf.white_windows_s)), gt.timestamps
    )
    ws = estimation_windows(seq, conf, params, starts, lens, clus)
    white_idx = np.arange(6)
    white = fit_variances(ws, white_idx, theta0, conf.max_iterations)
    per_length = {
        float(L): fit_variances(
            ws.subset(ws.length_s == L), white_idx, theta0, conf.max_iterations
        )
        for L in sorted(set(lens.tolist()))
    }
    theta = theta0.copy()
    theta[:6] = white.variance
    walk = None
    if conf.walk_windows_s:
        s2, l2, c2 = tiled_windows(
            est_blocks, tuple(sorted(conf.walk_windows_s)), gt.timestamps
        )
        if len(s2) >= 3:
            wl = estimation_windows(seq, conf, params, s2, l2, c2)
            walk = fit_variances(wl, np.arange(6, 12), theta, conf.max_iterations)
            theta[6:] = walk.variance
        else:
            logger.warning("too few random-walk windows; random walks from the base")
            theta[6:] = model_variances(base)[6:]
    else:
        theta[6:] = model_variances(base)[6:]
    model = model_from_variances(
        base, theta, name or f"estimated from motion ({seq.name})"
    )
    checks, _ = held_out_check(seq, conf, model, check_blocks)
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
