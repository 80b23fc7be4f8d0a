"""Does an SfM reconstruction agree with the gyro? COLMAP's relative rotations between
registered images against the integrated gyroscope.

For consecutive registered images i, j (camera stamps t_i < t_j) the error is the
angle of R_colmap_ij^-1 R_gyro_ij, where R_colmap_ij = cam_i_from_cam_j from COLMAP
and R_gyro_ij = R_bc^T body_i_from_body_j R_bc, the gyro (bias subtracted) integrated
over [t_i + td, t_j + td] (Kalibr's t_imu = t_cam + td) and moved into the camera by
cam0's T_BS rotation R_bc. The same over spans of `span_s` (drift) and from the first
registered image (accumulated drift, for the figure).

Each pair or span gets its own bound, the disagreement an agreeing reconstruction
can show, from the gyro and the calibration:

    bound = floor + b T + k sigma_c sqrt(T) + dR theta + dtd |w_j - R_ij^T w_i|

b: the gyro bias error (a rest estimate's residual, or the bias bound when none is
estimated), sigma_c: the gyro's white-noise density, k sigmas, theta: the gyro's
rotation over the pair (a camera-IMU rotation error dR turns it into an error of at
most dR theta), w_i, w_j: the rates at both ends (a time-offset error dtd shifts
both ends; a td of 0 counts as not stated, as in `timing.td_s`, and gets a larger
dtd), and a floor for COLMAP's own rotation error. A stated rolling shutter with
first-row stamps moves the times to the middle row's mid-exposure, the instant a
global-shutter pose stands for. A reconstruction is flagged when more than
`max_fraction_over` of its pairs or of its spans exceed their bound.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from frontend.clock import ShutterStamp
from frontend.config_ranges import ANGLE, UNIT, nonneg, pos, ranged
from frontend.geometry import log_so3
from frontend.noise import ImuNoiseModel
from frontend.tracking.gyro import GyroIntegrator
from frontend.types import ImuSamples, Sequence, Trajectory

from ..evaluation.records import inline, optional, to_json
from ..vio.initialization import InitConfig, is_static


@dataclass(frozen=True, kw_only=True)
class GyroCheckConfig:
    enabled: bool = True
    """Check the reconstruction against the gyro (sfm and compare)."""
    span_s: float = ranged(1.0, pos(3600))
    """Length of the spans over which the drift is measured, seconds."""
    bias_at_rest: bool = True
    """Estimate the gyro bias where the IMU rests at the start (else zero)."""
    rest_window_s: float = ranged(0.5, pos(3600))
    """The start's window that must rest (the estimator's test, `init`'s block
    means) for its mean gyro to be the bias, seconds."""
    bias_bound_rad_s: float = ranged(0.02, nonneg(1))
    """Gyro bias error when no bias is estimated and the sequence states no turn-on
    bias (3 of its sigma otherwise), rad/s (consumer gyros: up to ~1 deg/s)."""
    rest_bias_error_rad_s: float = ranged(0.002, nonneg(1))
    """Gyro bias error left after a rest estimate, rad/s."""
    gyro_noise_density: float = ranged(1e-3, pos(1))
    """Gyro white noise when the sequence states none, rad/s/sqrt(Hz)."""
    rotation_calibration_deg: float = ranged(1.0, ANGLE)
    """Uncertainty of the camera-IMU rotation (T_BS), degrees."""
    td_uncertainty_s: float = ranged(0.01, nonneg(1))
    """Uncertainty of a stated camera-IMU time offset, seconds."""
    td_unstated_uncertainty_s: float = ranged(0.03, nonneg(1))
    """Uncertainty of the time offset when the sequence states none (then td = 0),
    seconds (phones and action cameras: tens of milliseconds)."""
    colmap_floor_deg: float = ranged(0.3, ANGLE)
    """COLMAP's own relative-rotation error allowed on every pair and span,
    degrees."""
    sigmas: float = ranged(3.0, pos(100))
    """Gyro white noise allowed, in standard deviations."""
    max_fraction_over: float = ranged(0.1, UNIT)
    """Flag when more than this fraction of pairs or of spans exceed their bound."""


@dataclass(frozen=True, kw_only=True)
class GyroBias:
    """The gyro bias subtracted before integrating."""

    how: str
    """rest (the mean over the first rest window) or zero."""
    rad_s: list[float]
    """(3,) the bias, rad/s."""


@dataclass(frozen=True, kw_only=True)
class GyroCheckNumbers:
    """The check's numbers (`sfm.json` and `comparison.json`'s `gyro_check`).
    Error and bound statistics are median, p90 and max, degrees (NaN: none)."""

    num_images: int
    """Registered images within the IMU's span."""
    td_s: float
    """Camera-IMU offset used (t_imu = t_cam + td), seconds."""
    gyro_bias: GyroBias
    """The bias subtracted."""
    bound_terms: dict[str, float]
    """The bound's terms: bias_rad_s, noise_density (rad/s/sqrt(Hz)),
    rotation_calibration_rad, td_uncertainty_s, floor_rad."""
    sigmas: float
    """Gyro white noise allowed, standard deviations."""
    max_fraction_over: float
    """Flagged above this fraction of pairs or spans over their bound."""
    span_s: float
    """Span length, seconds."""
    pair_error_deg: dict[str, float]
    """Consecutive pairs' disagreement, degrees."""
    pair_bound_deg: dict[str, float]
    """Their bounds, degrees."""
    pair_fraction_over: float
    """Fraction of pairs over their bound."""
    span_error_deg: dict[str, float]
    """Spans' disagreement, degrees."""
    span_bound_deg: dict[str, float]
    """Their bounds, degrees."""
    span_fraction_over: float
    """Fraction of spans over their bound."""
    num_spans: int
    """Spans checked."""
    drift_max_deg: float
    """Largest accumulated disagreement from the first image, degrees."""
    drift_end_deg: float
    """Accumulated disagreement at the last image, degrees."""
    gyro_rotation_max_deg: float
    """Largest gyro rotation from the first image, degrees."""
    colmap_rotation_max_deg: float
    """Largest COLMAP rotation from the first image, degrees."""


@dataclass(frozen=True, kw_only=True)
class GyroSummary:
    """The verdict and its numbers as JSON holds them (one flat block)."""

    flagged: bool | None
    """Whether the reconstruction disagrees with the gyro (None: not checked)."""
    reason: str
    """Why flagged, why it agrees, or why it was not checked."""
    numbers: GyroCheckNumbers | None = inline(optional=True)
    """The check's numbers (None: not checked)."""
    report_line: str | None = optional()
    """The report's sentence (comparison.json only)."""

    def to_json(self) -> dict[str, Any]:
        return to_json(self)


@dataclass(frozen=True)
class GyroCheck:
    """The check's numbers (`summary()` goes to JSON) and the arrays of its figure."""

    flagged: bool
    reason: str  # why flagged, or why it agrees
    summary_numbers: GyroCheckNumbers
    times: np.ndarray  # (K,) camera stamps of the registered images, seconds
    colmap_angle_deg: np.ndarray  # (K,) rotation from the first image, COLMAP
    gyro_angle_deg: np.ndarray  # (K,) the same from the gyro
    drift_deg: np.ndarray  # (K,) angle of R_colmap_0k^-1 R_gyro_0k
    pair_error_deg: np.ndarray  # (K-1,) consecutive pairs
    pair_bound_deg: np.ndarray  # (K-1,)

    def record(self, with_report_line: bool = False) -> GyroSummary:
        """The verdict and numbers as JSON holds them."""
        line = self.report_line() if with_report_line else None
        return GyroSummary(
            flagged=self.flagged,
            reason=self.reason,
            numbers=self.summary_numbers,
            report_line=line,
        )

    def summary(self) -> dict[str, Any]:
        """`sfm.json`'s `gyro_check` mapping."""
        return self.record().to_json()

    def report_line(self) -> str:
        s = self.summary_numbers
        verdict = "DISAGREES with the gyro" if self.flagged else "agrees with the gyro"
        return (
            f"COLMAP {verdict}: consecutive pairs median"
            f" {s.pair_error_deg['median']:.2f} deg, p90"
            f" {s.pair_error_deg['p90']:.2f} deg"
            f" ({100 * s.pair_fraction_over:.0f} % over their bound, p90 bound"
            f" {s.pair_bound_deg['p90']:.2f} deg); {s.span_s:g} s spans p90"
            f" {s.span_error_deg['p90']:.2f} deg"
            f" ({100 * s.span_fraction_over:.0f} % over, p90 bound"
            f" {s.span_bound_deg['p90']:.2f} deg); accumulated drift max"
            f" {s.drift_max_deg:.1f} deg; {self.reason}."
        )


def gyro_bias(conf: GyroCheckConfig, imu: ImuSamples) -> tuple[np.ndarray, str]:
    """(3,) bias and how it was found: the mean over the first `rest_window_s` if
    the IMU rests there, else zero."""
    if conf.bias_at_rest:
        t0, t1 = float(imu.timestamps[0]), float(imu.timestamps[0]) + conf.rest_window_s
        if is_static(InitConfig(), imu, t0, t1):
            return imu.slice(t0, t1).gyro.mean(0), "rest"
    return np.zeros(3), "zero"


def _bias_error(conf: GyroCheckConfig, noise: ImuNoiseModel | None, how: str) -> float:
    if how == "rest":
        return conf.rest_bias_error_rad_s
    if noise is not None and np.any(noise.gyro_turn_on_bias > 0):
        return 3.0 * float(np.max(noise.gyro_turn_on_bias))
    return conf.bias_bound_rad_s


def _noise_density(conf: GyroCheckConfig, noise: ImuNoiseModel | None) -> float:
    if noise is None:
        return conf.gyro_noise_density
    return float(np.max(noise.gyro_sigma)) / np.sqrt(noise.rate_hz)


def _middle_row_delay(seq: Sequence, camera: int) -> float:
    """Seconds from a frame's stamp to its middle row's mid-exposure, the instant a
    global-shutter pose of a rolling-shutter image stands for."""
    shutter = seq.cameras[camera].shutter
    if shutter is None or shutter.stamp is not ShutterStamp.FIRST_ROW:
        return 0.0
    return 0.5 * (shutter.readout_s + shutter.exposure_s)


def _rate_change(R_ij: np.ndarray, w_i: np.ndarray, w_j: np.ndarray) -> np.ndarray:
    """|w_j - R_ij^T w_i|: shifting both ends of [t_i, t_j] by dt turns the rotation
    R_ij into exp(-w_i dt) R_ij exp(w_j dt), an error of this times dt (first
    order)."""
    return np.linalg.norm(w_j - np.einsum("nji,nj->ni", R_ij, w_i), axis=1)


def _angle_deg(R: np.ndarray) -> np.ndarray:
    return np.degrees(np.linalg.norm(log_so3(R).reshape(-1, 3), axis=1))


def _stats(x: np.ndarray) -> dict[str, float]:
    if not len(x):
        return {"median": float("nan"), "p90": float("nan"), "max": float("nan")}
    return {
        "median": float(np.median(x)),
        "p90": float(np.percentile(x, 90)),
        "max": float(np.max(x)),
    }


def check_reconstruction(
    conf: GyroCheckConfig, camera_trajectory: Trajectory, seq: Sequence, camera: int
) -> GyroCheck | None:
    """Check COLMAP's world_from_cam poses (camera stamps) of `camera` against
    `seq`'s gyro; None when fewer than 3 registered images lie within the IMU's
    span."""
    return check_rotations(
        conf,
        camera_trajectory,
        seq.imu,
        seq.cameras[camera].body_from_cam,
        td_s=float(seq.td_s or 0.0) + _middle_row_delay(seq, camera),
        noise=seq.noise,
        td_stated=bool(seq.td_s),  # 0: not set (`timing.td_s`)
    )


def check_rotations(
    conf: GyroCheckConfig,
    camera_trajectory: Trajectory,
    imu: ImuSamples,
    body_from_cam: np.ndarray,
    td_s: float = 0.0,
    noise: ImuNoiseModel | None = None,
    td_stated: bool = True,
) -> GyroCheck | None:
    """`check_reconstruction` on its parts: world_from_cam poses at camera stamps,
    the gyro, (4, 4) body_from_cam, the time from a stamp to the IMU clock (td,
    stated by the source or not) and the IMU noise the source states."""
    td = td_s
    t_imu = camera_trajectory.timestamps + td
    inside = (t_imu >= imu.timestamps[0]) & (t_imu <= imu.timestamps[-1])
    if inside.sum() < 3:
        return None
    t, t_imu = camera_trajectory.timestamps[inside], t_imu[inside]
    R_wc = camera_trajectory.world_from_body[inside, :3, :3]
    bias, how = gyro_bias(conf, imu)
    imu = ImuSamples(imu.timestamps, imu.gyro - bias, imu.accel)
    gyro = GyroIntegrator(imu)
    R_bc = body_from_cam[:3, :3]
    # body_t0_from_body_tk at every image, then in the camera: cam_0_from_cam_k
    R_b = np.stack([gyro.rotation(t_imu[0], tk) if k else np.eye(3)
                    for k, tk in enumerate(t_imu)])  # fmt: skip
    gyro_0k = R_bc.T @ R_b @ R_bc
    colmap_0k = R_wc[0].T @ R_wc
    rates_cam = (
        np.column_stack(
            [np.interp(t_imu, imu.timestamps, imu.gyro[:, i]) for i in range(3)]
        )
        @ R_bc
    )  # (K, 3) rows R_bc^T w
    terms = {
        "bias_rad_s": _bias_error(conf, noise, how),
        "noise_density": _noise_density(conf, noise),
        "rotation_calibration_rad": np.radians(conf.rotation_calibration_deg),
        "td_uncertainty_s": conf.td_uncertainty_s
        if td_stated
        else conf.td_unstated_uncertainty_s,
        "floor_rad": np.radians(conf.colmap_floor_deg),
    }

    def errors(i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rel_colmap = np.swapaxes(colmap_0k[i], 1, 2) @ colmap_0k[j]
        rel_gyro = np.swapaxes(gyro_0k[i], 1, 2) @ gyro_0k[j]
        err = _angle_deg(np.swapaxes(rel_colmap, 1, 2) @ rel_gyro)
        T = t_imu[j] - t_imu[i]
        bound = (
            terms["floor_rad"]
            + terms["bias_rad_s"] * T
            + conf.sigmas * terms["noise_density"] * np.sqrt(T)
            + terms["rotation_calibration_rad"] * np.radians(_angle_deg(rel_gyro))
            + terms["td_uncertainty_s"]
            * _rate_change(rel_gyro, rates_cam[i], rates_cam[j])
        )
        return err, np.degrees(bound)

    k = np.arange(len(t))
    pair_err, pair_bound = errors(k[:-1], k[1:])
    j = np.searchsorted(t, t + conf.span_s)
    ok = (j < len(t)) & (t[np.minimum(j, len(t) - 1)] - t <= 2 * conf.span_s)
    span_err, span_bound = errors(k[ok], j[ok])
    drift = _angle_deg(np.swapaxes(colmap_0k, 1, 2) @ gyro_0k)
    pair_over = float(np.mean(pair_err > pair_bound))
    span_over = float(np.mean(span_err > span_bound)) if len(span_err) else 0.0
    flagged = max(pair_over, span_over) > conf.max_fraction_over
    limit = f"{100 * conf.max_fraction_over:.0f} %"
    if flagged:
        worst = "spans" if span_over >= pair_over else "pairs"
        reason = (
            f"{100 * max(pair_over, span_over):.0f} % of its {worst} disagree with"
            f" the gyro beyond their bound (more than {limit}): not used as a"
            " reference"
        )
    else:
        reason = f"no more than {limit} of pairs or spans beyond their bound"
    numbers = GyroCheckNumbers(
        num_images=int(len(t)),
        td_s=td,
        gyro_bias=GyroBias(how=how, rad_s=bias.tolist()),
        bound_terms={key: float(v) for key, v in terms.items()},
        sigmas=conf.sigmas,
        max_fraction_over=conf.max_fraction_over,
        span_s=conf.span_s,
        pair_error_deg=_stats(pair_err),
        pair_bound_deg=_stats(pair_bound),
        pair_fraction_over=pair_over,
        span_error_deg=_stats(span_err),
        span_bound_deg=_stats(span_bound),
        span_fraction_over=span_over,
        num_spans=int(len(span_err)),
        drift_max_deg=float(drift.max()),
        drift_end_deg=float(drift[-1]),
        gyro_rotation_max_deg=float(_angle_deg(gyro_0k).max()),
        colmap_rotation_max_deg=float(_angle_deg(colmap_0k).max()),
    )
    return GyroCheck(
        flagged, reason, numbers, t, _angle_deg(colmap_0k), _angle_deg(gyro_0k),
        drift, pair_err, pair_bound,
    )  # fmt: skip


def plot_gyro_check(path, check: GyroCheck) -> None:
    """Rotation from the first registered image (COLMAP, gyro) and the
    disagreement over time (accumulated; consecutive pairs against their bound)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = check.times - check.times[0]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    top.plot(t, check.colmap_angle_deg, color="tab:blue", lw=1.5, label="COLMAP")
    top.plot(t, check.gyro_angle_deg, color="k", lw=1, ls="--", label="gyro")
    top.set_ylabel("rotation from first image (deg)")
    verdict = "FLAGGED" if check.flagged else "agrees"
    top.set_title(f"COLMAP vs integrated gyro: {verdict}")
    top.legend()
    top.grid(alpha=0.3)
    bottom.plot(t, check.drift_deg, color="tab:red", lw=1.5, label="accumulated drift")
    mid = 0.5 * (t[:-1] + t[1:])
    bottom.plot(mid, check.pair_error_deg, ".", color="tab:purple", ms=3,
                label="consecutive pair error")  # fmt: skip
    bottom.plot(mid, check.pair_bound_deg, color="tab:green", lw=1,
                label="pair bound")  # fmt: skip
    bottom.set_yscale("symlog", linthresh=1.0)
    bottom.set_xlabel("time from first registered image (s)")
    bottom.set_ylabel("disagreement (deg)")
    bottom.legend(fontsize=8)
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
