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

Two stages (`noise_from_motion.py` runs the procedure): the white-noise densities
from short windows (`white_windows_s`) with the random walks held, then the random
walks from long windows (`walk_windows_s`) with the white noise held, alternated
until neither moves. The trajectory's error (`TRAJECTORY` components) is held at the
bounded `ConsistencyConfig.gt_*` sigmas, as `imu consistency` holds it. The
recording's flight is cut into blocks of `block_s`, alternately used to estimate and
held out: the estimated model is checked by the two-sided NEES band of
`consistency.py` on the held-out windows only, and the window lengths it passes in
both position and rotation are the ones it is trusted at.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field, replace

import gtsam
import numpy as np

from frontend.config_ranges import DAY_S, between, pos, ranged
from frontend.noise import ImuNoiseModel
from frontend.types import Sequence, Trajectory

from ..vio.initialization import _interpolate_truth
from ..vio.preintegration import preintegrate
from .consistency import (
    ConsistencyConfig,
    _window,
    right_jacobian_so3,
)

logger = logging.getLogger(__name__)

WHITE = ("accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z")
WALK = ("accel_rw_x", "accel_rw_y", "accel_rw_z", "gyro_rw_x", "gyro_rw_y", "gyro_rw_z")
TRAJECTORY = ("trajectory_position", "trajectory_velocity", "trajectory_attitude")
COMPONENTS = WHITE + WALK + TRAJECTORY
"""The variance components: squared densities (white), squared random walks, and the
trajectory's own error (squared sigmas: position at each end, m; velocity at the
start, m/s; attitude at each end, rad), as `consistency._window` models it."""
Z95 = 1.959963984540054


@dataclass(frozen=True, kw_only=True)
class MotionNoiseConfig:
    """Windows, blocks and fit of `estimate_noise_from_motion`."""

    white_windows_s: tuple[float, ...] = ranged(
        (0.25, 0.5), pos(DAY_S), lengths=tuple(range(1, 17))
    )
    """Window lengths the white-noise densities are estimated on, seconds."""
    walk_windows_s: tuple[float, ...] = ranged(
        (2.0, 5.0), pos(DAY_S), lengths=tuple(range(0, 17))
    )
    """Window lengths the bias random walks are estimated on (white noise fixed);
    empty: the random walks stay the base model's."""
    check_windows_s: tuple[float, ...] = ranged(
        (0.25, 0.5, 1.0, 2.0, 5.0), pos(DAY_S), lengths=tuple(range(1, 65))
    )
    """Window lengths of the held-out consistency check, seconds."""
    block_s: float = ranged(10.0, pos(DAY_S))
    """The flight is cut into blocks of this length, alternately estimated on and held
    out, seconds (at least the longest window)."""
    spacing_s: float = ranged(1.5, pos(DAY_S))
    """Start spacing of the held-out check windows (as `imu consistency`), seconds."""
    sensitivity_substeps: int = ranged(1, between(1, 1000))
    """Preintegration substeps of the per-component covariances (the covariance of
    white noise does not depend on the hold; the mean uses `consistency.substeps`)."""
    max_iterations: int = ranged(100, between(1, 100_000))
    """Fisher-scoring iterations."""
    alternations: int = ranged(10, between(1, 1000))
    """At most this many rounds of (white noise with the walks held, walks with the
    white noise held); stops when no component moves by 0.1 %."""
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
    sens: np.ndarray  # (W, 15, 6, 6) covariance per unit of each component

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

    def select(self, names: tuple[str, ...]) -> VarianceFit:
        """The fit restricted to the components `names` (their marginal
        covariances)."""
        idx = np.array([self.names.index(n) for n in names])
        return dataclasses.replace(
            self,
            names=names,
            variance=self.variance[idx],
            cov_fisher=self.cov_fisher[np.ix_(idx, idx)],
            cov_robust=self.cov_robust[np.ix_(idx, idx)],
        )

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
    unit_att = replace(
        c,
        gt_position_sigma_m=0.0,
        gt_velocity_sigma_m_s=0.0,
        gt_attitude_sigma_rad=1.0,
        gt_gyro_bias_sigma_rad_s=0.0,
        gt_accel_bias_sigma_m_s2=0.0,
    )
    bias_only = replace(
        unit_att,
        gt_attitude_sigma_rad=0.0,
        gt_gyro_bias_sigma_rad_s=c.gt_gyro_bias_sigma_rad_s,
        gt_accel_bias_sigma_m_s2=c.gt_accel_bias_sigma_m_s2,
    )
    has_bias = c.gt_gyro_bias_sigma_rad_s > 0 or c.gt_accel_bias_sigma_m_s2 > 0
    rows_r, rows_g, rows_s = [], [], []
    for t0, L in zip(starts.tolist(), lengths.tolist(), strict=True):
        r, _, att = _window(unit_att, params, seq, t0, L)
        rows_r.append(r)
        # the trajectory's bias error stays a fixed term (`consistency.gt_*_bias`)
        bias_part = (
            _window(bias_only, params, seq, t0, L)[2] if has_bias else np.zeros((6, 6))
        )
        rows_g.append(bias_part)
        sens = np.zeros((15, 6, 6))
        sens[:12] = component_covariances(
            seq,
            params.n_gravity,
            t0,
            L,
            _bias_at(gt, t0),
            conf.sensitivity_substeps,
        )
        sens[12, 3:, 3:] = 2 * np.eye(3)  # position error at both ends
        sens[13, 3:, 3:] = L**2 * np.eye(3)  # velocity error at the start
        sens[14] = att
        rows_s.append(sens)
    return EstimationWindows(
        np.asarray(lengths, float),
        np.asarray(starts, float),
        np.asarray(cluster, int),
        np.array(rows_r).reshape(-1, 6),
        np.array(rows_g).reshape(-1, 6, 6),
        np.array(rows_s).reshape(-1, 15, 6, 6),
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


def trajectory_variances(conf: ConsistencyConfig) -> np.ndarray:
    """(3,) the TRAJECTORY components of the bounded `gt_*` sigmas."""
    return (
        np.array(
            [
                conf.gt_position_sigma_m,
                conf.gt_velocity_sigma_m_s,
                conf.gt_attitude_sigma_rad,
            ]
        )
        ** 2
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
