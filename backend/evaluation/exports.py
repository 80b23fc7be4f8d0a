"""A run folder's trajectory in the formats evaluation tools read: TUM, EuRoC CSV
(evo), KITTI, and an rpg_trajectory_evaluation result folder with trials.

Poses are those of the run's trajectory file (body = IMU in world), unchanged, except
KITTI's (cam0 relative to the first frame, with the ground truth the same way); the
COLMAP export (camera poses) is `backend/baselines/colmap_export.py`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from frontend.datasets import load_sequence
from frontend.datasets.csvio import read_numeric_csv, rotations_from_rows
from frontend.datasets.tum import format_tum, read_tum
from frontend.errors import InputError, MissingInputError
from frontend.geometry import inverse, make_pose, quat_wxyz_from_matrix
from frontend.types import Sequence, Trajectory

from .metrics import interpolate

DEFAULT_TRAJECTORY = "trajectory.txt"

EUROC_HEADER = (
    "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],"
    "q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"
)
# EuRoC's state_groundtruth_estimate0 columns after the pose
EUROC_STATE_HEADER = (
    ",v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1],"
    "b_w_RS_S_x [rad s^-1],b_w_RS_S_y [rad s^-1],b_w_RS_S_z [rad s^-1],"
    "b_a_RS_S_x [m s^-2],b_a_RS_S_y [m s^-2],b_a_RS_S_z [m s^-2]"
)
STATES_COLUMNS = 19  # states.csv: t, p, q wxyz, v, bg, ba, segment, td_s
COVARIANCE_FILE = "keyframe_covariance.csv"  # written with smoother.covariance
RUN_FILES = frozenset(
    {
        "config.yaml", "frame_status.csv", "frontend_stats.json", "keyframes.txt",
        "keyframes_fixed_lag.txt", "landmarks.ply", "metrics.json", "report.md",
        "states.csv", "tracks.npz", "trajectory.txt", "trajectory_batch.txt",
        COVARIANCE_FILE,
    }
)  # fmt: skip
"""The files `mobivio run` writes into a run folder (outputs must not replace them)."""
COVARIANCE_COLUMNS = 14  # t, segment, position (world) and rotation upper triangles


@dataclass(frozen=True)
class RunFolder:
    """What the exports need of a run folder."""

    path: Path
    trajectory: Trajectory  # body in world, from `trajectory_name`
    trajectory_name: str
    metrics: dict

    @property
    def td_s(self) -> float:
        """The run's final camera-IMU clock offset (t_imu = t_cam + td), s; 0 for a
        run without one."""
        timing = self.metrics.get("camera_timing")
        td = timing.get("td_s") if isinstance(timing, dict) else None
        if isinstance(td, bool) or not isinstance(td, (int, float)):
            return 0.0
        return float(td) if math.isfinite(td) else 0.0

    def pose_td(self, times: np.ndarray) -> np.ndarray:
        """The td each pose at `times` (IMU clock) was placed with: a frame is
        stamped t_cam + td with the td of the last keyframe before it (states.csv's
        td_s, refined online); the final td without states.csv."""
        times = np.asarray(times, float)
        try:  # an older run's states.csv has no td_s column
            t_kf, v = read_numeric_csv(
                self.path / "states.csv", STATES_COLUMNS, skip_rows=1
            )
        except (OSError, InputError):
            return np.full(len(times), self.td_s)
        td_kf = v[:, -1]
        k = np.searchsorted(t_kf, times, side="left") - 1
        return td_kf[np.clip(k, 0, len(t_kf) - 1)]

    @property
    def sequence_path(self) -> Path:
        path = self.metrics.get("sequence_path")
        if not isinstance(path, str):
            raise InputError(
                f"{self.path / 'metrics.json'}: no sequence_path; pass --sequence"
                " SEQUENCE"
            )
        return Path(path)


def read_run(run_dir: Path, trajectory_name: str = DEFAULT_TRAJECTORY) -> RunFolder:
    """A run folder's trajectory and metrics; InputError names what is missing."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise MissingInputError(f"{run_dir}: run folder not found")
    path = run_dir / trajectory_name
    if not path.is_file():
        raise MissingInputError(
            f"{path}: not found; is {run_dir} a mobivio run folder (mobivio run)?"
        )
    traj = read_states(path) if path.suffix == ".csv" else read_tum(path)
    if len(traj) == 0:
        raise InputError(f"{path}: no poses (the run never tracked)")
    metrics_path = run_dir / "metrics.json"
    metrics: dict = {}
    if metrics_path.is_file():
        try:
            metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise InputError(f"{metrics_path}: not valid JSON ({exc.msg})") from None
    return RunFolder(run_dir, traj, trajectory_name, metrics)


def run_sequence_of(run: RunFolder, sequence: Path | None = None) -> Sequence:
    """The sequence a run was made from (its metrics' sequence_path, or `sequence`)."""
    if sequence is not None:
        if not Path(sequence).exists():
            raise MissingInputError(f"--sequence {sequence}: not found")
        return load_sequence(Path(sequence))
    path = run.sequence_path
    if not path.exists():
        raise MissingInputError(
            f"{path}: the run's sequence is not there any more; pass --sequence"
            " SEQUENCE"
        )
    return load_sequence(path)


def read_states(path: Path) -> Trajectory:
    """A run's `states.csv` (keyframe poses with velocity and IMU biases)."""
    t, v = read_numeric_csv(path, STATES_COLUMNS, skip_rows=1)
    R = rotations_from_rows(path, v[:, 3:7])
    return Trajectory(
        t, make_pose(R, v[:, 0:3]), v[:, 7:10].copy(), v[:, 10:13].copy(), v[:, 13:16]
    )


def read_covariance(run_dir: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """Keyframe times and (N, 3, 3) position covariances in the world frame, m^2,
    from a run's `keyframe_covariance.csv` (None without one: an older run, or one
    without `smoother.covariance`)."""
    path = Path(run_dir) / COVARIANCE_FILE
    if not path.is_file():
        return None
    t, v = read_numeric_csv(path, COVARIANCE_COLUMNS, skip_rows=2, allow_nan=True)
    i, j = np.triu_indices(3)
    position = np.empty((len(t), 3, 3))
    position[:, i, j] = position[:, j, i] = v[:, 1:7]
    return t, position


def read_landmarks(run_dir: Path) -> np.ndarray:
    """(N, 3) landmarks of a run folder (`landmarks.ply`), world frame; none if
    absent."""
    path = Path(run_dir) / "landmarks.ply"
    if not path.is_file():
        return np.empty((0, 3))
    import open3d as o3d

    return np.asarray(o3d.io.read_point_cloud(path).points).reshape(-1, 3)


def stamps_ns(timestamps: np.ndarray) -> np.ndarray:
    """Seconds -> integer nanoseconds (float64 seconds near 1.4e9 resolve ~0.2 us)."""
    return np.round(np.asarray(timestamps, float) * 1e9).astype(np.int64)


def euroc_csv(traj: Trajectory) -> str:
    """EuRoC CSV (`#` header, ns stamps, p, q wxyz), as evo's `euroc` reader reads;
    with velocity and biases (states.csv) the 17 columns of EuRoC's ground truth."""
    q = quat_wxyz_from_matrix(traj.world_from_body[:, :3, :3])
    cols = [traj.positions, q]
    header = EUROC_HEADER
    v, bg, ba = traj.velocity, traj.gyro_bias, traj.accel_bias
    if v is not None and bg is not None and ba is not None:
        cols += [v, bg, ba]
        header += EUROC_STATE_HEADER
    values = np.hstack(cols)
    rows = [
        f"{ns}," + ",".join(f"{x:.17g}" for x in row)
        for ns, row in zip(stamps_ns(traj.timestamps), values, strict=True)
    ]
    return header + "\n" + "\n".join(rows) + "\n"


def kitti_text(poses: np.ndarray) -> str:
    """KITTI poses: the top 3x4 of each (4, 4) pose per line, row-major, no header."""
    rows = np.asarray(poses)[:, :3, :].reshape(len(poses), 12)
    return "\n".join(" ".join(f"{x:.17g}" for x in r) for r in rows) + "\n"


@dataclass(frozen=True)
class KittiExport:
    """A run in KITTI odometry's convention: each line the pose of cam0 in the frame
    of cam0 at the first exported frame (so the first is the identity), and the
    ground truth the same way on the same frames."""

    times: np.ndarray  # (N,) the frames' times, s
    poses: np.ndarray  # (N, 4, 4) cam0(first frame) from cam0(frame)
    ground_truth: np.ndarray | None  # (N, 4, 4) the same from the ground truth
    num_dropped: int  # frames of the run outside the ground truth (left out)
    note: str  # why there is no ground truth file, if there is none


def kitti_export(traj: Trajectory, sequence: Sequence) -> KittiExport:
    """The run's body poses as KITTI cam0 poses (world_from_body @ body_from_cam0,
    relative to the first frame) and, when the sequence has full-pose ground truth,
    that ground truth interpolated at the run's frames (as the run's ATE pairs
    them) in the same convention; frames without ground truth (outside its span, in
    a gap) are left out of both, so line i of one file is line i of the other."""
    if not sequence.cameras:
        raise InputError(
            f"{sequence.root}: the sequence has no camera; KITTI poses are cam0's"
        )
    body_from_cam = sequence.cameras[0].body_from_cam
    gt, note = sequence.ground_truth, ""
    est, gt_poses = traj, None
    if gt is None:
        note = "the sequence has no ground truth"
    elif gt.position_only:
        note = "the sequence's ground truth is positions only (KITTI needs poses)"
    else:
        at = interpolate(gt, traj.timestamps)
        if len(at) < 2:
            raise InputError(
                f"{sequence.root}: the ground truth ({gt.timestamps[0]:.3f} to"
                f" {gt.timestamps[-1]:.3f} s) covers {len(at)} of the run's frames"
                f" ({traj.timestamps[0]:.3f} to {traj.timestamps[-1]:.3f} s); is"
                " --sequence the run's sequence?"
            )
        est = traj.subset(np.isin(traj.timestamps, at.timestamps))
        cams = at.world_from_body @ body_from_cam
        gt_poses = inverse(cams[0]) @ cams
    cams = est.world_from_body @ body_from_cam
    return KittiExport(
        est.timestamps.copy(),
        inverse(cams[0]) @ cams,
        gt_poses,
        len(traj) - len(est),
        note,
    )


def kitti_times(times: np.ndarray) -> str:
    """KITTI's times.txt beside the poses: one time per line, seconds."""
    return "\n".join(f"{t:.9f}" for t in np.asarray(times)) + "\n"


def kitti_times_path(poses_path: Path) -> Path:
    """`poses.txt` -> `poses_times.txt` (evo's test data names them so)."""
    poses_path = Path(poses_path)
    return poses_path.with_name(poses_path.stem + "_times.txt")


def kitti_gt_path(poses_path: Path) -> Path:
    """`poses.txt` -> `poses_gt.txt` (evo's test data: KITTI_00_gt.txt)."""
    poses_path = Path(poses_path)
    return poses_path.with_name(poses_path.stem + "_gt.txt")


@dataclass(frozen=True)
class RpgFolder:
    """An rpg_trajectory_evaluation result folder: ground truth, N trials, config."""

    ground_truth: Trajectory
    estimates: tuple[Trajectory, ...]
    align_type: str = "posyaw"
    align_num_frames: int = -1
    margin_s: float = 1.0

    def files(self) -> dict[str, str]:
        """File name -> text. One trial is `stamped_traj_estimate.txt`; N trials are
        `stamped_traj_estimate0.txt` ... `{N-1}` (rpg's `--mul_trials N`)."""
        t0 = min(e.timestamps[0] for e in self.estimates) - self.margin_s
        t1 = max(e.timestamps[-1] for e in self.estimates) + self.margin_s
        gt = self.ground_truth.between(t0, t1)
        out = {"stamped_groundtruth.txt": format_tum(gt)}
        if len(self.estimates) == 1:
            out["stamped_traj_estimate.txt"] = format_tum(self.estimates[0])
        else:
            for i, est in enumerate(self.estimates):
                out[f"stamped_traj_estimate{i}.txt"] = format_tum(est)
        out["eval_cfg.yaml"] = (
            f"align_type: {self.align_type}\n"
            f"align_num_frames: {self.align_num_frames}\n"
        )
        return out


def rpg_folder(
    runs: list[RunFolder], sequence: Sequence, align_type: str = "posyaw"
) -> RpgFolder:
    """Trials of one sequence with its ground truth; InputError when the runs come
    from different sequences or the sequence has no full-pose ground truth."""
    paths = {r.metrics.get("sequence_path") for r in runs}
    if len(paths) > 1:
        raise InputError(
            "rpg trials must be runs of one sequence; got runs of "
            + ", ".join(sorted(str(p) for p in paths))
        )
    gt = sequence.ground_truth
    if gt is None:
        raise InputError(
            f"{sequence.root}: no ground truth; rpg_trajectory_evaluation needs"
            " stamped_groundtruth.txt"
        )
    if gt.position_only:
        raise InputError(
            f"{sequence.root}: the ground truth is positions only (leica0);"
            " rpg_trajectory_evaluation needs full poses"
        )
    return RpgFolder(gt, tuple(r.trajectory for r in runs), align_type)
