"""Trajectory metrics through evo: association, alignment (SE(3), Sim(3), pos+yaw,
none),
ATE and RPE with evo's statistics."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import TypeAlias

import numpy as np
from evo.core import filters, metrics, sync
from evo.core.geometry import GeometryException
from evo.core.trajectory import PosePath3D, PoseTrajectory3D
from scipy.spatial.transform import Rotation, Slerp

from frontend.config import StrEnum
from frontend.errors import InputError
from frontend.geometry import log_so3, make_pose, quat_wxyz_from_matrix
from frontend.types import Trajectory


class UndefinedMetric(InputError):
    """The metric cannot be computed from these trajectories (one of them does not
    move, too few poses pair up): `reason` says why, without the command-line fix
    that the message adds. A run reports it as a null metric with that reason."""

    def __init__(self, reason: str, fix: str = ""):
        super().__init__(f"{reason}; {fix}" if fix else reason)
        self.reason = reason


class Alignment(StrEnum):
    SE3 = "se3"
    SIM3 = "sim3"
    POSYAW = "posyaw"
    NONE = "none"


def to_evo(traj: Trajectory) -> PoseTrajectory3D:
    quat_wxyz = quat_wxyz_from_matrix(traj.world_from_body[:, :3, :3])
    return PoseTrajectory3D(traj.positions.copy(), quat_wxyz, traj.timestamps.copy())


@dataclass(frozen=True)
class AteResult:
    alignment: str
    num_pairs: int
    scale: float
    trans_stats: dict[str, float]  # rmse, mean, median, std, min, max, sse (m)
    rot_stats: dict[str, float]  # same, degrees
    errors_m: np.ndarray  # (N,) per associated pose
    timestamps: np.ndarray  # (N,)
    est_aligned: PosePath3D
    ref: PosePath3D
    aligned_from_est: (
        np.ndarray
    )  # (4, 4) rotation and translation applied (after scaling)


def _posyaw_align(ref: PoseTrajectory3D, est: PoseTrajectory3D) -> np.ndarray:
    """Rotation about z and translation minimizing position error (4-DoF, Horn on
    xy)."""
    p_ref, p_est = ref.positions_xyz, est.positions_xyz
    mu_r, mu_e = p_ref.mean(0), p_est.mean(0)
    a, b = (p_est - mu_e)[:, :2], (p_ref - mu_r)[:, :2]
    # evo's Umeyama rule (rank of the cross-covariance, here 2-D: >= 1 singular
    # value above eps): with no horizontal motion the yaw is noise
    d = np.linalg.svd(b.T @ a / len(a), compute_uv=False)
    if np.count_nonzero(d > np.finfo(d.dtype).eps) < 1:
        raise UndefinedMetric(
            "posyaw alignment is degenerate: the reference or the estimate does not"
            " move horizontally (static)",
            "use --align none",
        )
    yaw = np.arctan2(
        np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]),
        np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]),
    )
    R = np.array(
        [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    )
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = mu_r - R @ mu_e
    est.transform(T)
    return T


def interpolate(traj: Trajectory, t: np.ndarray) -> Trajectory:
    """Poses at times t inside traj's span (positions linear, rotations slerp), but
    not across a gap of the reference (TUM-VI's mocap has the rig leaving the room):
    times whose neighbouring samples are more than max(0.1 s, 5 median intervals)
    apart are left out."""
    ts = traj.timestamps
    inside = (t >= ts[0]) & (t <= ts[-1])
    if len(ts) > 2:
        dt = np.diff(ts)
        max_gap_s = max(0.1, 5 * float(np.median(dt)))
        j = np.clip(np.searchsorted(ts, t, side="right"), 1, len(ts) - 1)
        inside &= (ts[j] - ts[j - 1] <= max_gap_s) | np.isin(t, ts)
    t = t[inside]
    p = np.column_stack(
        [np.interp(t, traj.timestamps, traj.positions[:, i]) for i in range(3)]
    )
    R = Slerp(traj.timestamps, Rotation.from_matrix(traj.world_from_body[:, :3, :3]))(
        t
    ).as_matrix()
    return Trajectory(t, make_pose(R, p), point_in_body=traj.point_in_body)


AnyTrajectory: TypeAlias = Trajectory | PoseTrajectory3D | PosePath3D


def _as_trajectory(traj: AnyTrajectory, what: str, need: str) -> Trajectory:
    """Our `Trajectory` of an evo trajectory (strictly increasing stamps needed);
    `need` says what for, in the error."""
    if isinstance(traj, Trajectory):
        return traj
    t = getattr(traj, "timestamps", None)
    if t is None:
        raise InputError(f"{what} has no time stamps (a KITTI path): {need} needs them")
    t = np.asarray(t, float)
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        raise InputError(
            f"{what}: its time stamps repeat or go back; {need} needs them"
            " strictly increasing"
        )
    T = np.asarray(traj.poses_se3)
    return Trajectory(t.copy(), make_pose(T[:, :3, :3], T[:, :3, 3]))


def reference_at_estimate(ref: AnyTrajectory, est: AnyTrajectory) -> Trajectory:
    """The reference interpolated at the estimate's stamps, whether each is our
    `Trajectory` or an evo trajectory (what `mobivio eval` reads files into), so
    the command line evaluates as a run does (`run_io.compute_metrics`)."""
    t = getattr(est, "timestamps", None)
    if t is None:
        raise InputError(
            "the estimate has no time stamps (a KITTI path): the ground truth"
            " cannot be interpolated at it; leave out --interpolate-gt"
        )
    need = "interpolating the ground truth (--interpolate-gt)"
    return interpolate(_as_trajectory(ref, "the reference", need), np.asarray(t, float))


def _as_evo(traj: AnyTrajectory) -> PosePath3D:
    return to_evo(traj) if isinstance(traj, Trajectory) else traj


def associate(
    ref: AnyTrajectory, est: AnyTrajectory, max_diff_s: float = 0.01
) -> tuple[PosePath3D, PosePath3D]:
    """Pairs by nearest time stamp (evo's association); time-less paths pair by
    index."""
    r, e = _as_evo(ref), _as_evo(est)
    if not isinstance(r, PoseTrajectory3D) or not isinstance(e, PoseTrajectory3D):
        if r.num_poses != e.num_poses:
            raise InputError(
                f"paths without time stamps need equal lengths ({r.num_poses} vs"
                f" {e.num_poses})"
            )
        return r, e
    if r.num_poses == 0 or e.num_poses == 0:
        which = "reference" if r.num_poses == 0 else "estimate"
        raise UndefinedMetric(
            f"no poses to compare: the {which} has none (over the estimate's span)"
        )
    try:
        r, e = sync.associate_trajectories(r, e, max_diff=max_diff_s)
    except sync.SyncException:
        raise UndefinedMetric(
            f"no time stamps match within {max_diff_s:g} s (reference"
            f" {r.timestamps[0]:.3f} to {r.timestamps[-1]:.3f} s, estimate"
            f" {e.timestamps[0]:.3f} to {e.timestamps[-1]:.3f} s)",
            "both must use the same clock, in seconds",
        ) from None
    if r.num_poses < 3:
        raise UndefinedMetric(
            f"only {r.num_poses} poses associated within {max_diff_s:g} s (3 needed)",
            "check the time stamps",
        )
    return r, e


def ate(
    ref: Trajectory,
    est: Trajectory,
    alignment: Alignment = Alignment.SE3,
    max_diff_s: float = 0.01,
    interpolate_reference: bool = False,
) -> AteResult:
    """Absolute trajectory error (translation and rotation parts), as evo_ape computes
    it.

    With `interpolate_reference` the reference is first interpolated at the estimate's
    times: nearest-stamp association against a 48.53 Hz ground truth would otherwise
    add up to 10 ms of motion (centimetres on hand-held motion) to the error.
    """
    if interpolate_reference:
        ref = reference_at_estimate(ref, est)
    point = getattr(ref, "point_in_body", None)  # evo paths have none
    position_only = point is not None
    if point is not None:  # the estimate's prism vs it: translation only
        est = _point_trajectory(
            _as_trajectory(est, "the estimate", "a position-only reference"), point
        )
    r, e = associate(ref, est, max_diff_s)
    e = copy.deepcopy(e)
    scale, T = 1.0, np.eye(4)
    if alignment in (Alignment.SE3, Alignment.SIM3):
        try:
            rot, trans_vec, scale = e.align(
                r, correct_scale=alignment is Alignment.SIM3
            )
        except GeometryException:
            raise UndefinedMetric(
                f"{alignment.value} alignment is degenerate: the reference or the"
                " estimate does not move (static)",
                "use --align none",
            ) from None
        T[:3, :3], T[:3, 3] = rot, trans_vec
    elif alignment is Alignment.POSYAW:
        T = _posyaw_align(r, e)
    trans = metrics.APE(metrics.PoseRelation.translation_part)
    trans.process_data((r, e))
    if position_only:  # a position-only reference has no rotations to compare
        rot_stats = dict.fromkeys(trans.get_all_statistics(), float("nan"))
    else:
        rot = metrics.APE(metrics.PoseRelation.rotation_angle_deg)
        rot.error = rotation_errors_deg(r, e)  # evo's statistics of these errors
        rot_stats = {k: float(v) for k, v in rot.get_all_statistics().items()}
    return AteResult(
        alignment.value,
        r.num_poses,
        float(scale),
        {k: float(v) for k, v in trans.get_all_statistics().items()},
        rot_stats,
        trans.error.copy(),
        getattr(r, "timestamps", np.arange(r.num_poses, dtype=float)).copy(),
        e,
        r,
        T,
    )


def rotation_errors_deg(ref: PosePath3D, est: PosePath3D) -> np.ndarray:
    """(N,) angles of est^-1 ref's rotations, degrees: what evo's APE computes for
    `rotation_angle_deg`, on the stacked poses (evo's loop over poses cost ~0.4 ms a
    pose, 1.5 s of a 30 s run's metrics). Unlike evo, a rotation more than 1e-6 off
    orthonormal is not refused: scipy takes its nearest rotation (`Trajectory` allows
    1e-5, where evo raised)."""
    R_ref = np.asarray(ref.poses_se3)[:, :3, :3]
    R_est = np.asarray(est.poses_se3)[:, :3, :3]
    rel = np.swapaxes(R_est, 1, 2) @ R_ref
    return np.degrees(np.linalg.norm(log_so3(rel), axis=-1))


def _point_trajectory(traj: Trajectory, point_in_body: np.ndarray) -> Trajectory:
    """The track of a point fixed in the body (identity rotations)."""
    p = traj.positions + traj.world_from_body[:, :3, :3] @ point_in_body
    R = np.broadcast_to(np.eye(3), (len(traj), 3, 3))
    return Trajectory(traj.timestamps, make_pose(R, p), point_in_body=point_in_body)


def rpe(
    ref: Trajectory,
    est: Trajectory,
    delta_m: float,
    max_diff_s: float = 0.01,
    interpolate_reference: bool = False,
) -> dict[str, float] | None:
    """Relative pose error (translation, m) over segments of `delta_m` metres of
    path."""
    if interpolate_reference:
        ref = reference_at_estimate(ref, est)
    r, e = associate(ref, est, max_diff_s)
    metric = metrics.RPE(
        metrics.PoseRelation.translation_part,
        delta=delta_m,
        delta_unit=metrics.Unit.meters,
        all_pairs=False,
    )
    try:
        metric.process_data((r, e))
    except (metrics.MetricsException, filters.FilterException):
        return None  # path shorter than delta
    return {k: float(v) for k, v in metric.get_all_statistics().items()}
