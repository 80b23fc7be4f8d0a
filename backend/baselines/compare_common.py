"""What the two comparisons (`compare.py` with ground truth, `compare_reference.py`
without) share: camera trajectories, the run and SfM folders' files, point-cloud
statistics."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from frontend.errors import MissingInputError
from frontend.types import Trajectory

from .compare_numbers import ColmapRun, IcpFit, NearestNeighbour, PointCloudStats
from .gyro_check import GyroSummary


def camera_trajectory(traj: Trajectory, body_from_cam: np.ndarray) -> Trajectory:
    """world_from_cam = world_from_body @ body_from_cam, with the metric lever arm."""
    return Trajectory(traj.timestamps, traj.world_from_body @ body_from_cam)


def read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise MissingInputError(f"{path}: not found; is this a mobivio run/sfm folder?")
    return json.loads(path.read_text())


def read_point_clouds(run_dir: Path, sfm_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) VIO landmarks and (M, 3) COLMAP points, each in its own frame."""
    import open3d as o3d

    vio_pts = np.asarray(o3d.io.read_point_cloud(run_dir / "landmarks.ply").points)
    col_pts = np.asarray(o3d.io.read_point_cloud(sfm_dir / "points.ply").points)
    return vio_pts, col_pts


def cloud_stats(vio_points: np.ndarray, colmap_points: np.ndarray) -> PointCloudStats:
    """Nearest-neighbour distances VIO -> COLMAP (both in one frame), and ICP."""
    import open3d as o3d

    num_vio, num_colmap = int(len(vio_points)), int(len(colmap_points))
    if num_vio < 3 or num_colmap < 3:
        return PointCloudStats(num_vio=num_vio, num_colmap=num_colmap)
    a = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(vio_points))
    b = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(colmap_points))
    d = np.asarray(a.compute_point_cloud_distance(b))
    icp = o3d.pipelines.registration.registration_icp(
        a,
        b,
        0.05,
        np.eye(4),
        o3d.pipelines.registration.TransformationEstimationPointToPoint(),
    )
    return PointCloudStats(
        num_vio=num_vio,
        num_colmap=num_colmap,
        nn_distance_m=NearestNeighbour(
            median=float(np.median(d)),
            mean=float(d.mean()),
            p90=float(np.percentile(d, 90)),
        ),
        icp=IcpFit(
            fitness=float(icp.fitness),
            inlier_rmse_m=float(icp.inlier_rmse),
            correction_translation_m=float(np.linalg.norm(icp.transformation[:3, 3])),
        ),
    )


def transform_points(
    points: np.ndarray, T: np.ndarray, scale: float = 1.0
) -> np.ndarray:
    return (scale * points) @ T[:3, :3].T + T[:3, 3] if len(points) else points


def scaled(traj: Trajectory, scale: float) -> Trajectory:
    T = traj.world_from_body.copy()
    T[:, :3, 3] *= scale
    return Trajectory(traj.timestamps, T)


def gyro_line(g: GyroSummary) -> str:
    """The report's line on the gyro check."""
    if g.flagged is None:
        return f"Gyro check of COLMAP: {g.reason}."
    return f"**Gyro check:** {g.report_line}"


def colmap_numbers(sfm_info: dict[str, Any]) -> ColmapRun:
    """What `sfm.json` says of the reconstruction, as the comparison reports it."""
    return ColmapRun(
        registered=sfm_info["num_registered"],
        num_images=sfm_info["num_images"],
        registered_percent=100
        * sfm_info["num_registered"]
        / max(sfm_info["num_images"], 1),
        lost_images=sfm_info["lost_images"],
        run_time_s=sfm_info["timings_s"]["total_s"],
    )
