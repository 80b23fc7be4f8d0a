"""Camera timing: the camera-IMU clock offset td and the rolling shutter.

A frame stamped t_cam is placed at t_cam + td in the IMU clock (Kalibr's sign:
t_imu = t_cam + td); td comes from the config (e.g. Kalibr's `timeshift_cam_imu`).

Rolling shutter: a feature at row v (of H) was exposed readout * (v / H - 0.5) after
the stamp (stamp = mid-exposure of the middle row); over so short a time it moves at
its image velocity u (from the previous frame), so its position at the stamp is
xy - u * readout * (v / H - 0.5) (VINS-Mono's model). Approximations: constant image
velocity over the readout, first-order velocities from the previous frame.

Online td (`timing.estimate_td`, `TimeOffsetEstimator`, off by default): the
camera's rotation at every tracked frame from vision alone (PnP of its observations
against the window's landmarks, started at the estimated pose) is compared with the
gyro: rotation increments between frames `pair_s` apart, body frame, against the
gyro integrated over the same intervals shifted by a candidate td (the angular
velocity linear between samples: holding each sample over its interval would shift
the track by half a sample period, 10 ms at 48.53 Hz, which it did). The best td
over the last `td_window_s` (a constant gyro-bias correction fitted with it) is
searched on a grid and refined by a parabola, whose curvature gives its standard
deviation; every 5 frames td moves towards it by at most `td_max_step_s` when that
is below `td_max_sigma_s` and the difference is significant (> 2 sigma). td is seen
through changes of the angular velocity (a shifted rotation history differs by ~
td x the change between the two frames), so a device at rest or turning at a
constant rate leaves td where it is.

Tried and dropped: the reprojection residuals of the smoothed pose against image
velocities (VINS-Mono's model without td in the graph): the smoother pulls the
poses onto the image times, so the residuals do not show the offset (the estimate
went the wrong way); frame-to-frame rotations from two-view geometry absorb the
translation flow of hand-held motion (~12 % of the rotation). Limits, measured:
PnP rotations against a mono window's landmarks carry ~3 mrad of error per pair,
which leaves sigma ~2 ms over 5 s (docs/results.md); td as a state of the smoother
(VINS-Mono) would use every observation. Frames already in the window keep the td
they were placed with.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from frontend.tracking.tracker import FrameResult
from frontend.types import CameraCalibration, ImuSamples


@dataclass(frozen=True, kw_only=True)
class TimingConfig:
    td_s: float = 0.0
    """Prior camera-IMU clock offset, t_imu = t_cam + td (Kalibr's
    `timeshift_cam_imu`), seconds."""
    readout_s: float = 0.0
    """Rolling-shutter readout time of cam0, first row to last, seconds (0: global
    shutter)."""
    estimate_td: bool = False
    """Estimate td online from vision and gyro rotations (module docstring). Off by
    default: measured it converges in seconds, not to 1 ms (docs/results.md)."""
    td_window_s: float = 5.0
    """Frames of the last this many seconds enter the estimate."""
    td_max_offset_s: float = 0.1
    """td is searched within this of the prior td_s, s."""
    td_max_sigma_s: float = 0.004
    """td follows the estimate once its standard deviation is below this (and the
    estimate differs from td by more than twice it), s."""
    td_max_step_s: float = 0.001
    """Largest change of td per search (every 5 frames), s."""


class CameraTiming:
    """Shifts frame times by td (the config's, refined online with estimate_td) and
    corrects rolling shutter."""

    solve_every = 5  # frames between td searches

    def __init__(self, conf: TimingConfig, cam: CameraCalibration, imu: ImuSamples):
        self.conf, self.cam = conf, cam
        self.td = conf.td_s
        self.prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self.velocity: dict[int, np.ndarray] = {}
        self.offset = (
            TimeOffsetEstimator(conf, imu, cam.body_from_cam)
            if conf.estimate_td and len(imu) > 1
            else None
        )
        self._count = 0
        self.td_of: dict[int, float] = {}  # frame index -> td it was placed with

    @property
    def active(self) -> bool:
        return self.conf.readout_s > 0 or self.td != 0 or self.offset is not None

    def tracked(
        self, frame: FrameResult, T: np.ndarray, points: np.ndarray, xy: np.ndarray
    ) -> None:
        """A frame of a healthy segment (as `apply` returned it), its body pose
        (smoothed at keyframes, IMU-predicted between) and its observations of the
        window's landmarks: refine td for the frames to come."""
        td_used = self.td_of.pop(frame.index, None)
        for index in [i for i in self.td_of if i < frame.index]:
            del self.td_of[index]  # frames that never reached tracking
        if self.offset is None or td_used is None:
            return
        self.offset.add(frame.timestamp - td_used, T, points, xy)
        self._count += 1
        if self._count % self.solve_every:
            return
        est = self.offset.solve(self.conf.td_s)
        sigma = self.offset.sigma
        if est is None or sigma is None or sigma > self.conf.td_max_sigma_s:
            return
        if abs(est - self.td) < 2 * sigma:  # not significantly different: stay
            return
        step = self.conf.td_max_step_s
        self.td += float(np.clip(est - self.td, -step, step))

    def apply(self, frame: FrameResult) -> FrameResult:
        """The frame at IMU time t + td, its observations rolling-shutter corrected."""
        t = frame.timestamp
        if self.offset is not None:
            self.td_of[frame.index] = self.td
        vel = np.zeros_like(frame.xy)
        if self.prev is not None and len(frame.ids):
            t0, ids0, xy0 = self.prev
            _, a, b = np.intersect1d(ids0, frame.ids, return_indices=True)
            if t > t0:
                vel[b] = (frame.xy[b] - xy0[a]) / (t - t0)
        self.prev = (t, frame.ids, frame.xy)
        self.velocity = dict(zip(frame.ids.tolist(), vel, strict=True))
        xy = frame.xy
        if self.conf.readout_s > 0 and len(xy):
            K = self.cam.model.K
            row = xy[:, 1] * K[1, 1] + K[1, 2]
            dt = self.conf.readout_s * (row / self.cam.model.height - 0.5)
            xy = xy - vel * dt[:, None]
        return FrameResult(
            frame.index,
            t + self.td,
            frame.status,
            frame.keyframe,
            frame.ids,
            xy,
            frame.xy_right,
        )


class TimeOffsetEstimator:
    """td from camera rotations (PnP at keyframes) against the integrated gyro."""

    min_pairs = 20
    min_points = 10
    pair_s = 0.3

    def __init__(self, conf: TimingConfig, imu: ImuSamples, body_from_cam: np.ndarray):
        self.conf = conf
        self.t_imu, self.gyro = imu.timestamps, imu.gyro
        self.R_bc = body_from_cam[:3, :3]
        self.cam_from_body = np.linalg.inv(body_from_cam)
        self.track = _gyro_track(imu.timestamps, imu.gyro)
        self.t_cam: list[float] = []
        self.R_wb: list[np.ndarray] = []  # vision-only world_from_body rotations
        self.sigma: float | None = None  # of the last solve, s

    def reset(self) -> None:
        """A new segment: rotations of the old one are not compared across it."""
        self.t_cam.clear()
        self.R_wb.clear()

    def add(
        self, t_cam: float, T: np.ndarray, points: np.ndarray, xy: np.ndarray
    ) -> None:
        """A frame stamped t_cam (camera clock), its estimated body pose T (the PnP
        start) and its observations of the window's landmarks (world points,
        normalized cam0 xy)."""
        R = self._pnp_rotation(T, points, xy)
        if R is None:
            return
        self.t_cam.append(t_cam)
        self.R_wb.append(R)
        while self.t_cam[-1] - self.t_cam[0] > self.conf.td_window_s:
            self.t_cam.pop(0)
            self.R_wb.pop(0)

    def _pnp_rotation(
        self, T: np.ndarray, points: np.ndarray, xy: np.ndarray
    ) -> np.ndarray | None:
        if len(points) < self.min_points:
            return None
        cam_from_world = self.cam_from_body @ np.linalg.inv(T)
        rvec, _ = cv2.Rodrigues(cam_from_world[:3, :3])
        tvec = cam_from_world[:3, 3].copy()
        K = np.eye(3)
        pts = np.ascontiguousarray(points, np.float64)
        obs = np.ascontiguousarray(xy, np.float64)
        for _ in range(2):  # the second pass without the largest residuals
            ok, rvec, tvec = cv2.solvePnP(
                pts, obs, K, None, rvec, tvec, True, cv2.SOLVEPNP_ITERATIVE
            )
            if not ok:
                return None
            proj, _ = cv2.projectPoints(pts, rvec, tvec, K, None)
            err = np.linalg.norm(proj[:, 0] - obs, axis=1)
            keep = err <= 3 * np.median(err) + 1e-6
            if keep.all() or keep.sum() < self.min_points:
                break
            pts, obs = pts[keep], obs[keep]
        R_cw = cv2.Rodrigues(rvec)[0]
        return R_cw.T @ self.R_bc.T  # world_from_body

    def solve(self, prior: float) -> float | None:
        """The td that best aligns the vision rotations with the gyro, s (None: too
        few frames or too little excitation); its standard deviation in `sigma`."""
        n = len(self.t_cam)
        if n < self.min_pairs + 1:
            return None
        t = np.asarray(self.t_cam)
        R = np.asarray(self.R_wb)
        # pairs ~pair_s apart: the offset shows as td x (change of angular velocity
        # between the two), which grows with their distance while the PnP noise
        # does not
        first = np.arange(n)
        second = np.searchsorted(t, t + self.pair_s)
        first, second = first[second < n], second[second < n]
        if len(first) < self.min_pairs:
            return None
        dR_vis = Rotation.from_matrix(np.swapaxes(R[first], 1, 2) @ R[second])
        t0, t1 = t[first], t[second]
        gyro = (self.track, self.t_imu, self.gyro)

        def cost(td: float) -> float:
            return _alignment_cost(gyro, t0 + td, t1 + td, dR_vis, t1 - t0)

        span = self.conf.td_max_offset_s
        grid = prior + np.linspace(-span, span, 41)
        best = grid[int(np.argmin([cost(td) for td in grid]))]
        fine = best + np.linspace(-1, 1, 21) * (grid[1] - grid[0])
        costs = np.array([cost(td) for td in fine])
        k = int(np.clip(np.argmin(costs), 1, len(fine) - 2))
        a, b, c = np.polyfit(fine[k - 1 : k + 2] - fine[k], costs[k - 1 : k + 2], 2)
        if a <= 0:
            return None
        td = float(fine[k] - b / (2 * a))
        # cost ~ a (td - td*)^2 + minimum; residual variance per component
        dof = max(3 * len(first) - 4, 1)
        s2 = max(c - b * b / (4 * a), 1e-18) / dof
        self.sigma = float(np.sqrt(s2 / a))
        return td


def _gyro_track(t: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw orientations world'_from_body at the IMU stamps, the angular
    velocity linear between samples (each sample is the rate at its stamp; holding
    it over the interval would shift the track by half a sample period, 10 ms at
    48.53 Hz). Bias not removed: it is fitted with td."""
    steps = Rotation.from_rotvec(0.5 * (gyro[:-1] + gyro[1:]) * np.diff(t)[:, None])
    q = np.empty((len(t), 4))
    q[0] = (0.0, 0.0, 0.0, 1.0)
    x, y, z, w = q[0]
    for i, (bx, by, bz, bw) in enumerate(steps.as_quat().tolist(), start=1):
        x, y, z, w = (
            w * bx + x * bw + y * bz - z * by,
            w * by - x * bz + y * bw + z * bx,
            w * bz + x * by - y * bx + z * bw,
            w * bw - x * bx - y * by - z * bz,
        )
        q[i] = (x, y, z, w)
    return q


def _track_at(
    track: np.ndarray, t_imu: np.ndarray, gyro: np.ndarray, t: np.ndarray
) -> Rotation:
    """The track at times t: from the sample before, the integral of the linear
    angular velocity."""
    i = np.clip(np.searchsorted(t_imu, t, side="right") - 1, 0, len(t_imu) - 2)
    s = (t - t_imu[i])[:, None]
    rate = (gyro[i + 1] - gyro[i]) / (t_imu[i + 1] - t_imu[i])[:, None]
    return Rotation.from_quat(track[i]) * Rotation.from_rotvec(
        gyro[i] * s + 0.5 * rate * s * s
    )


def _alignment_cost(
    est: tuple[np.ndarray, np.ndarray, np.ndarray],
    t_from: np.ndarray,
    t_to: np.ndarray,
    dR_vis: Rotation,
    dt: np.ndarray,
) -> float:
    """Sum of squared rotation differences (rad^2) between the vision increments
    and the gyro's over the frame times (IMU clock), after the best constant gyro
    bias correction."""
    track, t_imu, gyro = est
    dR_gyro = _track_at(track, t_imu, gyro, t_from).inv() * _track_at(
        track, t_imu, gyro, t_to
    )
    e = (dR_gyro.inv() * dR_vis).as_rotvec()  # ~ -bias error x dt, plus noise
    c = (e * dt[:, None]).sum(0) / (dt * dt).sum()
    return float(np.sum((e - c * dt[:, None]) ** 2))
