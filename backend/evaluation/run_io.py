"""The run folder: config, trajectory (TUM), states, landmarks (PLY), metrics,
report."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from frontend.config import dump_yaml
from frontend.datasets.atomic import (
    atomic_dir,
    json_text,
    write_bytes_atomic,
    write_text_atomic,
)
from frontend.datasets.euroc_write import write_camera_yaml
from frontend.datasets.tum import format_tum
from frontend.geometry import quat_wxyz_from_matrix
from frontend.types import CameraCalibration, Sequence, Trajectory

from ..vio.config import PipelineConfig
from ..vio.covariance import world_blocks
from ..vio.pipeline import RunResult
from .exports import COVARIANCE_FILE
from .metrics import Alignment, AteResult, UndefinedMetric, ate, rpe
from .records import from_json
from .run_metrics import (
    AteMetrics,
    CalibrationMetrics,
    CameraTimingMetrics,
    KeyframeAte,
    PoseCovarianceMetrics,
    PosyawAte,
    RunMetrics,
    SegmentAte,
    SegmentInfo,
    TimingMetrics,
)

RPE_DELTAS_M = (1.0, 2.0, 5.0, 10.0)
ATE_REFERENCE = "ground truth interpolated at estimate times"


def states_csv(traj: Trajectory, segment: np.ndarray, td_s: np.ndarray) -> str:
    """Keyframe states, then the segment (tracking stretch) id and the camera-IMU
    clock offset td in use (t_imu = t_cam + td, seconds)."""
    q = quat_wxyz_from_matrix(traj.world_from_body[:, :3, :3])
    header = "t,px,py,pz,qw,qx,qy,qz,vx,vy,vz,bgx,bgy,bgz,bax,bay,baz,segment,td_s"
    cols = [
        traj.timestamps[:, None],
        traj.positions,
        q,
        traj.velocity,
        traj.gyro_bias,
        traj.accel_bias,
    ]
    rows = np.hstack([np.zeros((len(traj), 0)) if c is None else c for c in cols])
    lines = [
        ",".join(f"{x:.9f}" for x in r) + f",{int(i)},{td:.6f}"
        for r, i, td in zip(rows, segment, td_s, strict=True)
    ]
    return header + "\n" + "\n".join(lines) + "\n"


def covariance_csv(
    traj: Trajectory, segment: np.ndarray, covariance: np.ndarray
) -> str:
    """Keyframe pose covariances (the rows of states.csv): time, segment, the upper
    triangle of the position covariance in the world frame (m^2) and of the rotation
    covariance in the body frame (rad^2, GTSAM's Pose3 tangent); NaN: indeterminate."""
    position, rotation = world_blocks(traj.world_from_body, covariance)
    i, j = np.triu_indices(3)
    rows = np.hstack([position[:, i, j], rotation[:, i, j]])
    lines = [
        f"{t:.9f},{int(seg)}," + ",".join(f"{x:.6e}" for x in r)
        for t, seg, r in zip(traj.timestamps, segment, rows, strict=True)
    ]
    header = (
        "# keyframe pose covariance: position in the world frame (m^2), rotation in"
        " the body frame (rad^2); nan: indeterminate\n"
        "t,segment,pxx,pxy,pxz,pyy,pyz,pzz,rxx,rxy,rxz,ryy,ryz,rzz"
    )
    return header + "\n" + "\n".join(lines) + "\n"


def covariance_metrics(covariance: np.ndarray) -> PoseCovarianceMetrics:
    """The median position sigma over keyframes, sqrt(trace) of the position block
    (the predicted RMS of the 3-D position error), and the indeterminate count."""
    sigma = np.sqrt(np.trace(covariance[:, 3:, 3:], axis1=1, axis2=2))
    finite = sigma[np.isfinite(sigma)]
    return PoseCovarianceMetrics(
        position_sigma_m_p50=float(np.median(finite)) if len(finite) else None,
        num_indeterminate=len(sigma) - len(finite),
    )


def frame_status_csv(frame_log: list[tuple[float, int, str]]) -> str:
    """Every delivered frame: time, segment id (-1: none) and status."""
    rows = [f"{t:.9f},{seg},{status}" for t, seg, status in frame_log]
    return "t,segment,status\n" + "\n".join(rows) + "\n"


def segment_metrics(result: RunResult) -> dict[str, Any]:
    """Segments, start-up latency and the time not tracking (`RunMetrics` fields)."""
    log = result.frame_log
    times = np.array([t for t, _, _ in log])
    tracking = np.array([s == "tracking" for _, _, s in log])
    dt = np.diff(times, prepend=times[0]) if len(times) else times
    first = result.segments[0].start_t
    after = times >= first
    return {
        "first_frame_t": float(times[0]),
        "num_segments": len(result.segments),
        "num_reinitializations": len(result.segments) - 1,
        "startup_latency_s": result.segments[0].ready_t - float(times[0]),
        "time_initializing_s": float(first - times[0]) if len(times) else 0.0,
        "time_lost_s": float(dt[after & ~tracking].sum()),
        "frames_tracking": int(tracking.sum()),
        "frames_not_tracking": int((~tracking).sum()),
        "segments": [
            SegmentInfo(
                id=g.id,
                init_method=g.init_method,
                start_t=g.start_t,
                end_t=g.end_t,
                latency_s=g.latency_s,
                end_reason=g.end_reason,
            )
            for g in result.segments
        ],
    }


def write_ply(path: Path, points: np.ndarray) -> None:
    """Points (N, 3) as binary little-endian PLY with double x, y, z (the layout
    open3d writes; written here, because importing open3d cost 0.8 s of every run),
    atomically."""
    pts = np.ascontiguousarray(points, "<f8")
    if pts.size == 0:
        pts = pts.reshape(0, 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"{path}: points must be (N, 3), got {pts.shape}")
    header = "".join(
        f"{line}\n"
        for line in (
            "ply",
            "format binary_little_endian 1.0",
            f"element vertex {len(pts)}",
            *(f"property double {c}" for c in "xyz"),
            "end_header",
        )
    )
    write_bytes_atomic(path, header.encode("ascii") + pts.tobytes())


def compute_metrics(result: RunResult, seq: Sequence) -> RunMetrics:
    """The run's numbers (`metrics.json`)."""
    f, s = result.frontend, result.smoother
    upd = np.asarray(s.update_ms) if s.update_ms else np.zeros(1)
    t = result.timings_s
    cov = result.keyframe_covariance
    timing = TimingMetrics(
        frontend_s=t["frontend_s"],
        backend_s=t["backend_s"],
        total_s=t["total_s"],
        sequence_s=t["sequence_s"],
        real_time_factor=t["real_time_factor"],
        frontend_cpu_s=t["frontend_cpu_s"],
        estimator_cpu_s=t["estimator_cpu_s"],
        cpu_per_sequence_s=t["cpu_per_sequence_s"],
        update_ms_p50=float(np.percentile(upd, 50)),
        update_ms_p95=float(np.percentile(upd, 95)),
        frontend_ms_per_frame=f.ms_per_frame,
        covariance_ms_p50=None if cov is None else float(np.median(s.covariance_ms)),
    )
    camera_timing = CameraTimingMetrics(
        td_s=float(result.keyframe_td[-1]) if len(result.keyframe_td) else 0.0,
        td_estimated=result.td_estimated,
        readout_s=result.readout_s,
        rolling_shutter_stamp=result.shutter_stamp,
        td_at_bound_keyframes=result.td_at_bound_keyframes,
        exposure_changes=f.exposure_changes,
        exposure_gain_range=(f.exposure_gain_range[0], f.exposure_gain_range[1]),
    )
    calibration = (
        None
        if result.calibration is None
        else from_json(CalibrationMetrics, result.calibration, "calibration")
    )
    gt = seq.ground_truth
    return RunMetrics(
        sequence=seq.name,
        sequence_path=str(Path(seq.root).resolve()),
        init_method=result.init_method,
        lag_s=result.lag_s,
        num_frames=f.num_frames,
        num_keyframes=s.num_keyframes,
        num_landmarks=s.num_landmarks,
        tracked_frames=f.num_frames - f.frame_status.get("skipped", 0),
        dropped_frames={
            k: v for k, v in f.frame_status.items() if k not in ("ok", "skipped")
        },
        frames_without_imu=seq.frames_without_imu,
        frontend_resets=f.num_resets,
        recoveries=dict(s.recoveries),
        num_recoveries=int(sum(s.recoveries.values())),
        zupt_keyframes=s.zupt_keyframes,
        **segment_metrics(result),
        camera_timing=camera_timing,
        calibration=calibration,
        timing=timing,
        pose_covariance=None if cov is None else covariance_metrics(cov),
        **({} if gt is None else accuracy_metrics(gt, result)),
    )


def _ate_or_reason(
    gt: Trajectory, traj: Trajectory, alignment: Alignment = Alignment.SE3
) -> AteResult | str:
    """The ATE of `traj` against the interpolated truth, or why it is undefined (a
    static or too-short stretch: the alignment has nothing to fix it)."""
    try:
        return ate(gt, traj, alignment, interpolate_reference=True)
    except UndefinedMetric as exc:
        return exc.reason


def _percent(rmse: float, path: float) -> float:
    return 100 * rmse / max(path, 1e-9)


def accuracy_metrics(gt: Trajectory, result: RunResult) -> dict[str, Any]:
    """ATE (SE(3) and 4-DoF), per segment and per keyframe estimate, and RPE (the
    `RunMetrics` accuracy fields). A metric that cannot be computed is None, with
    `undefined_reason`: the run and its other numbers are kept."""
    traj = result.trajectory
    gt_span = gt.positions[
        (gt.timestamps >= traj.timestamps[0]) & (gt.timestamps <= traj.timestamps[-1])
    ]
    path = float(np.linalg.norm(np.diff(gt_span, axis=0), axis=1).sum())
    a = _ate_or_reason(gt, traj)
    if isinstance(a, str):
        se3 = AteMetrics(
            alignment="se3",
            reference=ATE_REFERENCE,
            rmse_m=None,
            mean_m=None,
            median_m=None,
            max_m=None,
            rot_rmse_deg=None,
            num_pairs=0,
            path_length_m=path,
            rmse_percent_of_path=None,
            undefined_reason=a,
        )
    else:
        st = a.trans_stats
        se3 = AteMetrics(
            alignment="se3",
            reference=ATE_REFERENCE,
            rmse_m=st["rmse"],
            mean_m=st["mean"],
            median_m=st["median"],
            max_m=st["max"],
            rot_rmse_deg=a.rot_stats["rmse"],
            num_pairs=a.num_pairs,
            path_length_m=path,
            rmse_percent_of_path=_percent(st["rmse"], path),
        )
    # VIO convention (rpg_trajectory_evaluation): gravity makes roll and pitch
    # observable, so 4-DoF (position + yaw) alignment beside SE(3)
    posyaw = _ate_or_reason(gt, traj, Alignment.POSYAW)
    if isinstance(posyaw, str):
        four = PosyawAte(
            alignment="posyaw",
            rmse_m=None,
            max_m=None,
            rot_rmse_deg=None,
            rmse_percent_of_path=None,
            undefined_reason=posyaw,
        )
    else:
        four = PosyawAte(
            alignment="posyaw",
            rmse_m=posyaw.trans_stats["rmse"],
            max_m=posyaw.trans_stats["max"],
            rot_rmse_deg=posyaw.rot_stats["rmse"],
            rmse_percent_of_path=_percent(posyaw.trans_stats["rmse"], path),
        )
    # keyframe states three ways, on the same keyframes and tracks: as first
    # estimated (causal), as they left the fixed-lag window, and batch smoothing
    keyframe_ate = {
        "causal": result.keyframes,
        "fixed_lag": result.smoothed,
        "batch": result.batch,
    }
    return {
        "ate": se3,
        "ate_segments": _segment_ates(gt, result),
        "ate_posyaw": four,
        "rpe": {f"{d:g}m": _rpe_or_none(gt, traj, d) for d in RPE_DELTAS_M},
        "ate_keyframes": {
            name: _ate_summary(gt, kf)
            for name, kf in keyframe_ate.items()
            if kf is not None
        },
    }


def _rpe_or_none(
    gt: Trajectory, traj: Trajectory, delta_m: float
) -> dict[str, float] | None:
    """RPE statistics, None when undefined (path shorter than delta, too few
    poses)."""
    try:
        return rpe(gt, traj, delta_m, interpolate_reference=True)
    except UndefinedMetric:
        return None


def _segment_ates(gt: Trajectory, result: RunResult) -> list[SegmentAte]:
    """SE(3) ATE of each segment aligned on its own (a re-initialized segment has
    its own position and yaw gauge); None with the reason when it cannot be
    computed (fewer than 3 poses, a static segment)."""
    out = []
    for seg in result.segments:
        rows = np.flatnonzero(result.trajectory_segment == seg.id)
        a: AteResult | str = (
            f"{len(rows)} tracking poses: at least 3 needed for an SE(3) alignment"
        )
        path = None
        if len(rows) >= 3:
            part = result.trajectory.subset(rows)
            a = _ate_or_reason(gt, part)
            path = gt.between(part.timestamps[0], part.timestamps[-1]).path_length_m
        if isinstance(a, str):
            entry = SegmentAte(
                id=seg.id,
                num_poses=int(len(rows)),
                rmse_m=None,
                path_length_m=path,
                rmse_percent_of_path=None,
                undefined_reason=a,
            )
        else:
            assert path is not None
            entry = SegmentAte(
                id=seg.id,
                num_poses=int(len(rows)),
                rmse_m=a.trans_stats["rmse"],
                path_length_m=path,
                rmse_percent_of_path=_percent(a.trans_stats["rmse"], path),
            )
        out.append(entry)
    return out


def _ate_summary(gt: Trajectory, traj: Trajectory) -> KeyframeAte:
    a = _ate_or_reason(gt, traj)
    if isinstance(a, str):
        return KeyframeAte(
            rmse_m=None, rot_rmse_deg=None, num_pairs=0, undefined_reason=a
        )
    return KeyframeAte(
        rmse_m=a.trans_stats["rmse"],
        rot_rmse_deg=a.rot_stats["rmse"],
        num_pairs=a.num_pairs,
    )


def refined_camera(
    cam: CameraCalibration, calib: dict[str, Any], n: int
) -> CameraCalibration:
    """Camera n with the refined extrinsics (and cam0 with its pinhole intrinsics,
    if refined): `camN_refined.yaml` in the run folder is its EuRoC/Kalibr
    sensor.yaml with the final td (distortion as written), for the next run. cam1
    of a stereo rig moves with cam0 (its relative pose and intrinsics as written)."""
    model = cam.model
    if "intrinsics" in calib and n == 0:
        fx, fy, cx, cy = calib["intrinsics"]
        K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        model = dataclasses.replace(model, K=K)
    return dataclasses.replace(
        cam, model=model, body_from_cam=np.asarray(calib["body_from_cams"][n], float)
    )


def write_run(
    out_dir: Path,
    conf: PipelineConfig,
    seq: Sequence,
    result: RunResult,
    metrics: RunMetrics | None = None,
) -> RunMetrics:
    """Write the whole run folder atomically; returns the metrics."""
    from .report import write_report

    metrics = compute_metrics(result, seq) if metrics is None else metrics
    with atomic_dir(out_dir) as tmp:
        write_text_atomic(tmp / "config.yaml", dump_yaml(conf))
        write_text_atomic(tmp / "trajectory.txt", format_tum(result.trajectory))
        write_text_atomic(tmp / "keyframes.txt", format_tum(result.keyframes))
        write_text_atomic(tmp / "keyframes_fixed_lag.txt", format_tum(result.smoothed))
        if result.batch is not None:
            write_text_atomic(tmp / "trajectory_batch.txt", format_tum(result.batch))
        write_text_atomic(
            tmp / "states.csv",
            states_csv(result.keyframes, result.keyframe_segment, result.keyframe_td),
        )
        write_text_atomic(tmp / "frame_status.csv", frame_status_csv(result.frame_log))
        cov = result.keyframe_covariance
        if cov is not None:
            write_text_atomic(
                tmp / COVARIANCE_FILE,
                covariance_csv(result.keyframes, result.keyframe_segment, cov),
            )
        if result.calibration is not None:
            for n, cam in enumerate(seq.cameras[:2]):
                write_camera_yaml(
                    tmp / f"{cam.name}_refined.yaml",
                    refined_camera(cam, result.calibration, n),
                    td_s=metrics.camera_timing.td_s,
                    readout_s=result.readout_s if n == 0 else None,
                )
        write_ply(tmp / "landmarks.ply", result.landmarks)
        shutil.copyfile(result.tracks_file, tmp / "tracks.npz")
        write_text_atomic(
            tmp / "frontend_stats.json",
            json.dumps(dataclasses.asdict(result.frontend), indent=1),
        )
        write_report(tmp, seq, result, metrics)
        write_text_atomic(tmp / "metrics.json", json_text(metrics.to_json()))
    return metrics
