"""Is the noise model consistent with real data? NEES of preintegration windows.

For each window [t0, t0 + L] of a recording with ground truth, the IMU is
preintegrated from the ground-truth state at t0 with the ground-truth biases
(`gtsam.PreintegratedImuMeasurements`: white noise only, the biases are given) and
the prediction is compared with the ground truth at t0 + L. The error is

    r = [phi, e_p],  phi = Log(R_pred^T R_true)          (rad, body frame at t0 + L)
                     e_p = R_0^T (p_true - p_pred)        (m, body frame at t0)

GTSAM's `preintMeasCov()` is the covariance of its tangent-space vector
zeta = [theta, dP, dV] (rotation first; `TangentPreintegration`, dP and dV in the
body frame at t0, deltaR = Exp(theta)), so phi = Jr(theta) d_theta and e_p = d_dP:
the covariance of r is J Sigma_zeta[:6, :6] J^T with J = diag(Jr(theta), I).

The ground truth has its own errors, and they enter every window; they are added to
the covariance to first order, as independent errors with the sigmas of
`ConsistencyConfig` (see docs/results.md for how the defaults were bounded): the
position at both ends (2 sigma_p^2 I on e_p), the velocity at t0 (sigma_v^2 L^2 I),
the attitude at both ends (on phi: 2 sigma_att^2 I; on e_p: [dP]x sigma_att^2 [dP]x^T,
the tilt times the gravity part of dP, plus the cross term) and the biases (through
the bias Jacobian of GTSAM's own first-order bias correction).

NEES = r^T C^-1 r, chi^2 with 3 (position, rotation) or 6 (pose) degrees of freedom
when the model is right. The verdict is two-sided, on the mean NEES of each window
length (`mean_nees_band`, `verdict`): inside the 99.73 % band of the mean of n_eff
independent windows (`independent_windows`) it is consistent, above it the model is
overconfident (its sigmas too small), below it underconfident. `rest_noise_model`
measures white noise the reference study's way on a recording's first seconds at
rest (rotor vibration the datasheet ignores).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace

import gtsam
import numpy as np
from scipy.stats import chi2

from frontend.config_ranges import DAY_S, between, nonneg, pos, ranged
from frontend.errors import InputError
from frontend.geometry import log_so3, skew
from frontend.imu_noise.allan import overlapping_adev
from frontend.noise import ImuNoiseModel
from frontend.types import Sequence, Trajectory

from ..vio.initialization import _interpolate_truth
from ..vio.noise_model import NoiseConfig
from ..vio.preintegration import preintegrate

COVERAGE = 0.9973
"""Two-sided 3-sigma probability: a window is inside when its NEES is below the
chi^2 quantile at this probability; the band on a mean NEES holds this much of it."""

VERDICTS = ("consistent", "overconfident", "underconfident")


@dataclass(frozen=True, kw_only=True)
class ConsistencyConfig:
    """Windows and ground-truth error model of `mobivio imu consistency`."""

    windows_s: tuple[float, ...] = ranged(
        (0.25, 0.5, 1.0, 2.0, 5.0), pos(DAY_S), lengths=tuple(range(1, 65))
    )
    """Window lengths, seconds."""
    spacing_s: float = ranged(1.5, pos(DAY_S))
    """Time between window starts (the same starts for every length), seconds."""
    flight_speed_m_s: float = ranged(0.2, nonneg(1000))
    """Windows lie between the first and last time the ground-truth speed exceeds
    this (the flight), m/s; 0: the whole ground truth."""
    margin_s: float = ranged(1.0, nonneg(DAY_S))
    """Kept clear of the flight's (or ground truth's) ends, seconds."""
    substeps: int = ranged(4, between(1, 1000))
    """Preintegration steps per IMU interval (linear interpolation between them)."""
    short_window_s: float = ranged(1.0, pos(DAY_S))
    """`recommended_inflation` centres the mean NEES of windows up to this length on
    chi^2's mean, s."""
    gt_position_sigma_m: float = ranged(2.5e-4, nonneg(1000))
    """Ground-truth position error (each end), m."""
    gt_velocity_sigma_m_s: float = ranged(2e-3, nonneg(1000))
    """Ground-truth velocity error at the window start, m/s."""
    gt_attitude_sigma_rad: float = ranged(2.5e-4, nonneg(10))
    """Ground-truth attitude error (each end, per axis), rad."""
    gt_gyro_bias_sigma_rad_s: float = ranged(0.0, nonneg(10))
    """Ground-truth gyroscope bias error, rad/s."""
    gt_accel_bias_sigma_m_s2: float = ranged(0.0, nonneg(100))
    """Ground-truth accelerometer bias error, m/s^2."""
    random_walk: bool = False
    """Add the model's bias random walk inside each window to its covariance (GTSAM's
    combined preintegration, the bias known at the start); off: white noise only.
    `imu characterize SEQUENCE` checks its estimate with it on."""


@dataclass(frozen=True, kw_only=True)
class ConsistencyRunConfig:
    """What `mobivio imu consistency --set` reaches: `noise.*` and `consistency.*`."""

    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)
    """The noise model under test (device, inflation), as in a pipeline config."""
    consistency: ConsistencyConfig = dataclasses.field(
        default_factory=ConsistencyConfig
    )
    """Windows and the ground truth's error model."""


@dataclass(frozen=True)
class WindowNees:
    """Errors and covariances of the windows of one length."""

    length_s: float
    starts: np.ndarray  # (W,) seconds
    error: np.ndarray  # (W, 6) [phi (rad, body at end), e_p (m, body at start)]
    cov_imu: np.ndarray  # (W, 6, 6) IMU white noise, mapped to the error
    cov_gt: np.ndarray  # (W, 6, 6) ground-truth errors, mapped to the error

    @property
    def n_eff(self) -> int:
        """Independent windows among these (`independent_windows`)."""
        return independent_windows(self.starts, self.length_s)

    def nees(self, inflation: float = 1.0, use_gt: bool = True) -> np.ndarray:
        """(W, 3) NEES of [position, rotation, pose], with the IMU covariance scaled
        by inflation^2 (a factor on every IMU standard deviation)."""
        cov = inflation**2 * self.cov_imu + (self.cov_gt if use_gt else 0.0)
        out = np.empty((len(self.error), 3))
        for w, (r, c) in enumerate(zip(self.error, cov, strict=True)):
            out[w, 0] = r[3:] @ np.linalg.solve(c[3:, 3:], r[3:])
            out[w, 1] = r[:3] @ np.linalg.solve(c[:3, :3], r[:3])
            out[w, 2] = r @ np.linalg.solve(c, r)
        return out


def independent_windows(starts: np.ndarray, length_s: float) -> int:
    """Effective number of independent windows of `length_s` started at `starts`:
    the largest set of windows that do not overlap (greedy from the first start,
    optimal for equal lengths).

    Why this and not an effective sample size from the autocorrelation of the
    per-window NEES: under the hypothesis tested (the noise model is right, white
    noise, ground-truth biases) windows that do not overlap integrate disjoint noise,
    so their NEES are independent by construction, whereas overlapping ones share
    noise (2 s and 5 s windows started every 1.5 s or 0.25 s share up to 95 % of it).
    Two windows sharing a fraction f of their noise have NEES correlated by about
    f^2, so the NEES of all n windows, each correlated with its m - 1 overlapping
    neighbours on either side, have a mean whose variance is at most that of
    n / m ~ n_eff independent ones: the band from n_eff is conservative (never
    narrower than the truth), and exact when the windows do not overlap (simulated
    in tests/test_consistency.py: 2 s windows every 0.25 s over 100 s, 393 windows,
    n_eff = 50, while the mean's variance is that of ~108 independent ones). An
    autocorrelation estimate from 20-90 windows is itself noisy (it can exceed n or
    collapse on one outlier) and measures the correlation of the model under test,
    not of the hypothesis the band is for."""
    n = 0
    end = -np.inf
    for t0 in np.sort(np.asarray(starts, float)):
        if t0 >= end - 1e-9:
            n += 1
            end = t0 + length_s
    return n


def mean_nees_band(
    dof: int, n_eff: int, coverage: float = COVERAGE
) -> tuple[float, float]:
    """Central `coverage` interval of the mean NEES of `n_eff` independent windows
    when the model is right: n_eff * mean ~ chi^2(n_eff * dof)."""
    lo, hi = chi2.ppf([(1 - coverage) / 2, (1 + coverage) / 2], n_eff * dof) / n_eff
    return float(lo), float(hi)


def verdict(mean: float, band: tuple[float, float]) -> str:
    """The verdict: "consistent" when `mean` is inside `band` (both sides),
    "overconfident" above it (errors larger than the covariance says),
    "underconfident" below it."""
    if mean > band[1]:
        return "overconfident"
    if mean < band[0]:
        return "underconfident"
    return "consistent"


def right_jacobian_so3(theta: np.ndarray) -> np.ndarray:
    """Jr(theta): Exp(theta + d) = Exp(theta) Exp(Jr(theta) d) to first order."""
    a = float(np.linalg.norm(theta))
    K = skew(theta)
    if a < 1e-8:
        return np.eye(3) - 0.5 * K
    return np.eye(3) - (1 - np.cos(a)) / a**2 * K + (a - np.sin(a)) / a**3 * K @ K


def flight_interval(gt: Trajectory, conf: ConsistencyConfig) -> tuple[float, float]:
    """(first, last) time the ground-truth speed exceeds `conf.flight_speed_m_s` (the
    whole ground truth when it is 0), seconds; windows keep `conf.margin_s` inside."""
    t = gt.timestamps
    lo, hi = float(t[0]), float(t[-1])
    if conf.flight_speed_m_s > 0:
        if gt.velocity is None:
            raise InputError(
                "ground truth without velocity: pass --set"
                " consistency.flight_speed_m_s=0 to use all of it"
            )
        fast = t[np.linalg.norm(gt.velocity, axis=1) > conf.flight_speed_m_s]
        if len(fast) < 2:
            raise InputError(
                f"ground truth never faster than {conf.flight_speed_m_s} m/s: lower"
                " consistency.flight_speed_m_s (0: use all of it)"
            )
        lo, hi = float(fast[0]), float(fast[-1])
    return lo, hi


def window_starts(gt: Trajectory, conf: ConsistencyConfig) -> np.ndarray:
    """Window start times over the flight, the same for every length, snapped to
    ground-truth samples (ends are samples too when the lengths are multiples of the
    ground truth's period)."""
    t = gt.timestamps
    lo, hi = flight_interval(gt, conf)
    starts = np.arange(
        lo + conf.margin_s, hi - max(conf.windows_s) - conf.margin_s, conf.spacing_s
    )
    # on ground-truth samples: interpolating a 20 Hz ground truth between them adds
    # its own error (on V1_01 it raises the 0.25 s position NEES by ~40 %)
    starts = np.unique(t[np.clip(np.searchsorted(t, starts), 0, len(t) - 1)])
    if len(starts) < 3:
        raise InputError(
            f"only {len(starts)} windows of {max(conf.windows_s)} s fit in the"
            f" {hi - lo:.1f} s of ground truth: use shorter consistency.windows_s"
        )
    return starts


def usable_windows(gt: Trajectory, conf: ConsistencyConfig) -> tuple[float, ...]:
    """The window lengths of `conf` without the longest ones that leave fewer than 3
    windows in the ground truth (a short sequence still tests its short windows);
    InputError (window_starts') when not even the shortest fits."""
    lengths = tuple(sorted(conf.windows_s))
    for n in range(len(lengths), 1, -1):
        try:
            window_starts(gt, replace(conf, windows_s=lengths[:n]))
        except InputError:
            continue
        return lengths[:n]
    window_starts(gt, replace(conf, windows_s=lengths[:1]))
    return lengths[:1]


def walk_only(
    params: gtsam.PreintegrationCombinedParams,
) -> gtsam.PreintegrationCombinedParams:
    """`params` with the white noise and integration noise zeroed (bias random walks
    kept)."""
    out = gtsam.PreintegrationCombinedParams(params.n_gravity)
    zero = np.zeros((3, 3))
    out.setAccelerometerCovariance(zero)
    out.setGyroscopeCovariance(zero)
    out.setIntegrationCovariance(zero)
    out.setBiasAccCovariance(params.getBiasAccCovariance())
    out.setBiasOmegaCovariance(params.getBiasOmegaCovariance())
    return out


def _error(pred: gtsam.NavState, T0: np.ndarray, T1: np.ndarray) -> np.ndarray:
    R_pred = pred.pose().rotation().matrix()
    phi = log_so3(R_pred.T @ T1[:3, :3])
    e_p = T0[:3, :3].T @ (T1[:3, 3] - pred.pose().translation())
    return np.concatenate([phi, e_p])


def _window(
    conf: ConsistencyConfig,
    params: gtsam.PreintegrationCombinedParams,
    seq: Sequence,
    t0: float,
    length_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(error (6,), IMU covariance (6, 6), ground-truth covariance (6, 6))."""
    assert seq.ground_truth is not None
    T0, v0, bg, ba = _interpolate_truth(seq.ground_truth, t0)
    T1 = _interpolate_truth(seq.ground_truth, t0 + length_s)[0]
    bias = gtsam.imuBias.ConstantBias(ba, bg)
    pim = preintegrate(
        params, seq.imu, t0, t0 + length_s, bias, conf.substeps, combined=False
    )
    assert isinstance(pim, gtsam.PreintegratedImuMeasurements)
    state0 = gtsam.NavState(gtsam.Pose3(T0), v0)
    r = _error(pim.predict(state0, bias), T0, T1)
    zeta = pim.preintegrated()
    J = np.eye(6)
    J[:3, :3] = right_jacobian_so3(zeta[:3])
    cov_imu = J @ pim.preintMeasCov()[:6, :6] @ J.T
    if conf.random_walk:  # the covariance is linear in the components: add the walk
        walk = preintegrate(
            walk_only(params), seq.imu, t0, t0 + length_s, bias, 1, combined=True
        )
        cov_imu = cov_imu + J @ walk.preintMeasCov()[:6, :6] @ J.T
    # ground truth: attitude at the start moves phi by -dR^T d and e_p by [dP]x d
    G_att = np.vstack([-pim.deltaRij().matrix().T, skew(pim.deltaPij())])
    cov_gt = conf.gt_attitude_sigma_rad**2 * (G_att @ G_att.T)
    cov_gt[:3, :3] += conf.gt_attitude_sigma_rad**2 * np.eye(3)  # attitude at the end
    cov_gt[3:, 3:] += (
        2 * conf.gt_position_sigma_m**2 + (conf.gt_velocity_sigma_m_s * length_s) ** 2
    ) * np.eye(3)
    # biases: GTSAM's first-order bias correction is linear, a difference is exact
    G_bias = np.empty((6, 6))
    h = 1e-4
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        moved = gtsam.imuBias.ConstantBias(ba + d[:3], bg + d[3:])
        G_bias[:, k] = (_error(pim.predict(state0, moved), T0, T1) - r) / h
    s = np.r_[[conf.gt_accel_bias_sigma_m_s2] * 3, [conf.gt_gyro_bias_sigma_rad_s] * 3]
    cov_gt += G_bias @ np.diag(s**2) @ G_bias.T
    return r, cov_imu, cov_gt


def window_nees(
    conf: ConsistencyConfig,
    params: gtsam.PreintegrationCombinedParams,
    seq: Sequence,
    length_s: float,
    starts: np.ndarray,
) -> WindowNees:
    """Errors and mapped covariances of the windows [t0, t0 + length_s]."""
    if seq.ground_truth is None:
        raise InputError(f"{seq.root}: no ground truth to check the noise model with")
    if seq.ground_truth.position_only:
        raise InputError(
            f"{seq.root}: the ground truth has positions only (leica0); the check"
            " needs full poses and velocities"
        )
    rows = [_window(conf, params, seq, float(t0), length_s) for t0 in starts]
    return WindowNees(
        length_s,
        np.asarray(starts, float),
        np.array([r[0] for r in rows]),
        np.array([r[1] for r in rows]),
        np.array([r[2] for r in rows]),
    )


def recommended_inflation(
    windows: list[WindowNees], max_length_s: float, inflation: float = 1.0
) -> float:
    """Inflation (a factor on every IMU sigma, absolute: it includes the `inflation`
    the windows were computed with) that brings the mean position and rotation NEES
    of the windows up to `max_length_s` to chi^2's mean, 3, from both sides: the
    factor k for which the largest of these means is 3 r and the smallest 3 / r
    (max * min = 9, the spread centred on 3 in ratio), so no window is pushed far
    from consistency to cure another. With one window length and one block it makes
    that mean exactly 3. Below 1 when the model is underconfident (its sigmas too
    large)."""
    short = [w for w in windows if w.length_s <= max_length_s + 1e-9] or windows[:1]

    def off(k: float) -> float:
        means = np.concatenate([w.nees(k)[:, :2].mean(0) for w in short])
        return float(np.log(means.max() / 3.0) + np.log(means.min() / 3.0))

    lo, hi = 1e-3, 1e3
    if off(lo) <= 0.0:
        return lo * inflation
    if off(hi) >= 0.0:
        return hi * inflation
    for _ in range(60):  # every NEES falls monotonically with k: bisect in log k
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if off(mid) <= 0.0 else (mid, hi)
    return float(np.sqrt(lo * hi) * inflation)


def rest_noise_model(
    seq: Sequence, base: ImuNoiseModel, tau_s: float, max_speed_m_s: float = 0.02
) -> tuple[ImuNoiseModel, float]:
    """White noise while the device rests at the start (ground-truth speed below
    `max_speed_m_s`): density from the Allan deviation at `tau_s`; returns the model
    (other fields from `base`) and the rest duration used, seconds.

    Vibration (rotors) is not white: its Allan deviation falls faster than
    tau^-1/2, so the density is read at the time scale of the windows.
    """
    gt, imu = seq.ground_truth, seq.imu
    if gt is None or gt.velocity is None:
        raise InputError(f"{seq.root}: ground truth with velocity needed to find rest")
    moving = gt.timestamps[np.linalg.norm(gt.velocity, axis=1) > max_speed_m_s]
    t0 = imu.timestamps[0] + 0.5  # away from start-up
    t1 = (moving[0] if len(moving) else imu.timestamps[-1]) - 0.5  # and take-off
    rest = imu.slice(t0, t1)
    m = np.array([max(1, int(round(tau_s * rest.rate_hz)))])
    dens = []
    for data in (rest.accel, rest.gyro):
        adev = overlapping_adev(data - data.mean(0), 1 / rest.rate_hz, m).adev[0]
        dens.append(adev * np.sqrt(tau_s))  # white noise: adev(tau) = N / sqrt(tau)
    model = dataclasses.replace(
        base,
        name=f"measured at rest ({t1 - t0:.1f} s)",
        accel_sigma=dens[0] * np.sqrt(base.rate_hz),
        gyro_sigma=dens[1] * np.sqrt(base.rate_hz),
    )
    return model, float(t1 - t0)
