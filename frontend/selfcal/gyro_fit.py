"""Camera-IMU rotation, time offset and gyro bias from image rotations against the
integrated gyro (no calibration target).

Model: an image pair stamped (t0, t1) in the camera clock was exposed at IMU times
t0 + td, t1 + td (Kalibr's sign, t_imu = t_cam + td). With R_bc = body_from_cam's
rotation and the gyro integrated over that span with its bias b removed,
cam_t0_from_cam_t1 = R_bc^T Rg(t0 + td, t1 + td; b) R_bc. The residual of a pair is
log(R_img^T R_bc^T Rg R_bc) (rad, camera frame at t1).

1. Coarse td: the camera's angular speed |log R_img| / dt does not depend on R_bc;
   it is cross-correlated (Pearson) with the gyro's mean speed over each shifted
   interval on a grid of td (`td_step_s` within +-`max_td_s`), with a parabola
   through the peak.
2. Start: R_bc by Kabsch between the gyro's and the images' rotation vectors when
   the motion turns about at least two axes, else the rotation written in the
   sequence; the bias as the mean difference of the two rates.
3. Gauss-Newton (Levenberg-Marquardt damped, Huber-weighted) on R_bc (right
   perturbation exp(delta), delta in the camera frame), td and b, with numerical
   Jacobians of the 7 parameters.

Observability: the information of delta, with td and b marginalized (a Schur
complement of J^T W J / sigma^2, sigma^2 from the weighted residuals), gives each
camera axis's standard deviation. A perturbation delta changes a pair's residual by
about theta x delta (theta its rotation vector), so the rotation about an axis is
seen only through turns about the *other* axes: a motion that turns about one axis
alone leaves the extrinsic rotation about that axis unobservable (the rotation that
tilts it stays observable). Directions whose standard deviation exceeds
`max_rotation_sigma_deg` are not estimated: the fit is solved again with delta held
at zero along them (the prior, the rotation written in the sequence), and they are
reported as unobservable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..types import ImuSamples
from .least_squares import (
    Gyro,
    State,
    axis_sigmas,
    huber_weights,
    information,
    residuals,
    rotation_marginal,
    solve,
)
from .rotations import ImageRotations, kabsch


@dataclass(frozen=True)
class GyroCameraFit:
    """The estimate from one set of image rotations (see the module doc)."""

    body_from_cam_rot: np.ndarray  # (3, 3)
    td_s: float  # t_imu = t_cam + td
    gyro_bias: np.ndarray  # (3,) rad/s, body frame
    rotation_sigma_deg: np.ndarray  # (3,) about camera x, y, z (inf: unobservable)
    td_sigma_s: float
    bias_sigma: np.ndarray  # (3,) rad/s
    observable: np.ndarray  # (3,) bool per camera axis
    td_observable: bool  # sigma within the limit and the peak inside the search
    info_eigvals: np.ndarray  # (3,) information of delta, 1/rad^2, ascending
    info_eigvecs: np.ndarray  # (3, 3) columns: camera-frame directions
    excitation_rms_rad_s: np.ndarray  # (3,) RMS rate about camera x, y, z
    residual: np.ndarray  # (K, 3) rad, per pair at the estimate
    pair_t0: np.ndarray  # (K,) s: the pairs fitted (camera clock)
    pair_t1: np.ndarray  # (K,) s
    weight: np.ndarray  # (K,) Huber weights at the estimate
    residual_rms_deg: float  # weighted RMS of |residual| per pair
    coarse_td_s: float
    td_grid_s: np.ndarray  # (G,) coarse search grid
    td_corr: np.ndarray  # (G,) Pearson correlation of angular speeds
    start: str  # "kabsch" or "written"
    num_pairs: int
    iterations: int
    notes: list[str] = field(default_factory=list)


def coarse_td(
    gyro: Gyro, rot: ImageRotations, max_td_s: float, step_s: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """(td at the correlation peak, grid, correlation) of angular speeds."""
    dt = rot.t1 - rot.t0
    cam_speed = np.linalg.norm(rot.rotvec, axis=1) / dt
    grid = np.arange(-max_td_s, max_td_s + 0.5 * step_s, step_s)
    a = rot.t0[None, :] + grid[:, None]
    b = rot.t1[None, :] + grid[:, None]
    speed = np.linalg.norm(gyro.mean_rates(a, b), axis=-1)
    valid = gyro.covers(a, b)
    corr = np.full(len(grid), np.nan)
    for g in range(len(grid)):
        ok = valid[g]
        if ok.sum() >= 10 and np.std(cam_speed[ok]) > 0 and np.std(speed[g, ok]) > 0:
            corr[g] = np.corrcoef(cam_speed[ok], speed[g, ok])[0, 1]
    if not np.any(np.isfinite(corr)):
        return 0.0, grid, corr
    k = int(np.nanargmax(corr))
    td = float(grid[k])
    if 0 < k < len(grid) - 1 and np.all(np.isfinite(corr[k - 1 : k + 2])):
        y0, y1, y2 = corr[k - 1 : k + 2]
        den = y0 - 2 * y1 + y2
        if den < 0:
            td += float(0.5 * (y0 - y2) / den) * step_s
    return td, grid, corr


@dataclass(frozen=True)
class FitSettings:
    """What `fit` needs from `SelfCalConfig` (kept apart: frontend-only math)."""

    max_td_s: float
    td_step_s: float
    huber_k: float
    max_iterations: int
    max_rotation_sigma_deg: float
    max_td_sigma_s: float
    min_rate_rad_s: float
    min_td_correlation: float


def _bias_guess(gyro: Gyro, rot: ImageRotations, R_bc: np.ndarray, td: float):
    dt = rot.t1 - rot.t0
    body = gyro.mean_rates(rot.t0 + td, rot.t1 + td)
    return np.median(body - (rot.rotvec / dt[:, None]) @ R_bc.T, axis=0)


def _start(
    gyro: Gyro, rot: ImageRotations, written: np.ndarray, td: float, k: float
) -> tuple[State, str]:
    """The lower-cost start of Kabsch (rates, body vs camera) and the written R."""
    dt = rot.t1 - rot.t0
    body = gyro.mean_rates(rot.t0 + td, rot.t1 + td) * dt[:, None]
    cands = [(written, "written")]
    if len(rot) >= 3:
        cands.append((kabsch(body, rot.rotvec), "kabsch"))
    best: tuple[float, State, str] | None = None
    for R, name in cands:
        s = State(R, td, _bias_guess(gyro, rot, R, td))
        r = residuals(gyro, rot, s.R_bc, s.td, s.bias)
        w, _ = huber_weights(r, k)
        cost = float(np.sum(w * np.sum(r * r, axis=1)))
        if best is None or cost < best[0]:
            best = (cost, s, name)
    assert best is not None
    return best[1], best[2]


def fit(
    imu: ImuSamples,
    rot: ImageRotations,
    written_body_from_cam_rot: np.ndarray,
    settings: FitSettings,
) -> GyroCameraFit:
    """Coarse td, start, refinement and observability (see the module doc)."""
    gyro = Gyro(imu)
    td0, grid, corr = coarse_td(gyro, rot, settings.max_td_s, settings.td_step_s)
    rot = rot.subset(gyro.covers(rot.t0 + td0 - 0.05, rot.t1 + td0 + 0.05))
    k, n_it = settings.huber_k, settings.max_iterations
    start, how = _start(gyro, rot, written_body_from_cam_rot, td0, k)
    s, iterations = solve(gyro, rot, start, np.eye(3), k, n_it)
    info, w, _ = information(gyro, rot, s, k, np.eye(3))
    sig, lam, V = axis_sigmas(rotation_marginal(info))
    limit = np.radians(settings.max_rotation_sigma_deg)
    notes = []
    basis = np.eye(3)
    if np.any(1.0 / np.sqrt(np.maximum(lam, 1e-30)) > limit):
        basis = V[:, 1.0 / np.sqrt(np.maximum(lam, 1e-30)) <= limit]
        prior = State(written_body_from_cam_rot, s.td, s.bias)
        s, more = solve(gyro, rot, prior, basis, k, n_it)
        iterations += more
        notes.append(
            f"{3 - basis.shape[1]} rotation direction(s) unobservable: held at the"
            " rotation written in the sequence (the prior)"
        )
        info, w, _ = information(gyro, rot, s, k, np.eye(3))
        sig, lam, V = axis_sigmas(rotation_marginal(info))
    info_r, _, _ = information(gyro, rot, s, k, basis)
    cov = np.linalg.inv(info_r)
    r = residuals(gyro, rot, s.R_bc, s.td, s.bias)
    norm = np.linalg.norm(r, axis=1)
    dt = rot.t1 - rot.t0
    rates = rot.rotvec / dt[:, None]
    return GyroCameraFit(
        body_from_cam_rot=s.R_bc,
        td_s=s.td,
        gyro_bias=s.bias,
        rotation_sigma_deg=np.degrees(sig),
        td_sigma_s=float(np.sqrt(cov[-4, -4])),
        bias_sigma=np.sqrt(np.diag(cov)[-3:]),
        observable=np.degrees(sig) <= settings.max_rotation_sigma_deg,
        td_observable=bool(
            np.sqrt(cov[-4, -4]) <= settings.max_td_sigma_s
            and abs(td0) < settings.max_td_s - 2 * settings.td_step_s
            and np.nanmax(corr) >= settings.min_td_correlation
            and np.max(np.sqrt(np.mean(rates**2, axis=0))) >= settings.min_rate_rad_s
        ),
        info_eigvals=lam,
        info_eigvecs=V,
        excitation_rms_rad_s=np.sqrt(np.mean(rates**2, axis=0)),
        residual=r,
        pair_t0=rot.t0,
        pair_t1=rot.t1,
        weight=w,
        residual_rms_deg=float(np.degrees(np.sqrt(np.sum(w * norm**2) / np.sum(w)))),
        coarse_td_s=td0,
        td_grid_s=grid,
        td_corr=corr,
        start=how,
        num_pairs=len(rot),
        iterations=iterations,
        notes=notes,
    )


def residual_at(
    imu: ImuSamples,
    rot: ImageRotations,
    body_from_cam_rot: np.ndarray,
    td_s: float,
    huber_k: float,
) -> tuple[float, float]:
    """(Huber-weighted RMS, median) of |residual| in degrees at a given rotation and
    td, with the gyro bias that fits them best (the median rate difference)."""
    gyro = Gyro(imu)
    rot = rot.subset(gyro.covers(rot.t0 + td_s, rot.t1 + td_s))
    bias = _bias_guess(gyro, rot, body_from_cam_rot, td_s)
    r = residuals(gyro, rot, body_from_cam_rot, td_s, bias)
    w, _ = huber_weights(r, huber_k)
    norm = np.linalg.norm(r, axis=1)
    rms = float(np.degrees(np.sqrt(np.sum(w * norm**2) / np.sum(w))))
    return rms, float(np.degrees(np.median(norm)))
