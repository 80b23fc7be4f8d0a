"""Small bundle adjustment of the moving start's visual structure (GTSAM), built from
the same factor helpers as the smoother (`factors.py`)."""

from __future__ import annotations

import logging

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X

from frontend.geometry import inverse
from frontend.types import CameraCalibration

from . import factors
from .alignment_types import AlignmentConfig
from .factors import RobustLoss, to_pose3
from .observations import Obs

logger = logging.getLogger(__name__)


def _reprojection_norm(cam_from_c0: np.ndarray, p: np.ndarray, xy: np.ndarray) -> float:
    pc = cam_from_c0[:3, :3] @ p + cam_from_c0[:3, 3]
    if not pc[2] > 1e-6:
        return np.inf
    return float(np.linalg.norm(pc[:2] / pc[2] - xy))


def bundle_adjust(
    poses: dict[int, np.ndarray],
    points: dict[int, np.ndarray],
    obs: list[Obs],
    cams: tuple[CameraCalibration, ...],
    stereo: bool,
    scale_pair: tuple[int, int] | None,
    conf: AlignmentConfig,
) -> tuple[dict[int, np.ndarray], float]:
    """Poses (cam_from_c0) and points (c0, updated in place) refined; returns the
    poses and the reprojection RMS in pixels.

    The first pose is held at the identity; mono fixes its scale gauge with a range
    factor at the bootstrap baseline `scale_pair`. The "body" of each pose key is
    camera 0 itself (cam1 enters through its extrinsics relative to cam0).
    """
    noise = factors.pixel_noise(1.0, RobustLoss.HUBER, 1.345)
    cal = [factors.calibration(c) for c in cams[: 2 if stereo else 1]]
    cam_from = [gtsam.Pose3()]
    if stereo:
        cam_from.append(
            to_pose3(inverse(cams[0].body_from_cam) @ cams[1].body_from_cam)
        )
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for i, P in poses.items():
        values.insert(X(i), to_pose3(inverse(P)))  # c0_from_cam
    used = set()
    gate = 3 * conf.max_reprojection_px / float(cams[0].model.K[0, 0])
    for i, P in poses.items():
        for t, (xy, xr) in obs[i].items():
            if t not in points or _reprojection_norm(P, points[t], xy) > gate:
                continue  # PnP outliers stay out
            px = factors.to_pixels(cams[0], xy)
            graph.add(factors.projection_factor(i, t, px, noise, cal[0], cam_from[0]))
            if stereo and np.all(np.isfinite(xr)):
                pr = factors.to_pixels(cams[1], xr)
                graph.add(
                    factors.projection_factor(i, t, pr, noise, cal[1], cam_from[1])
                )
            used.add(t)
    for t in used:
        values.insert(L(t), points[t])
    first = min(poses)
    graph.add(
        gtsam.PriorFactorPose3(
            X(first), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
        )
    )
    if scale_pair is not None:
        a, b = scale_pair
        d = float(np.linalg.norm(inverse(poses[b])[:3, 3] - inverse(poses[a])[:3, 3]))
        graph.add(
            gtsam.RangeFactorPose3(
                X(a), X(b), d, gtsam.noiseModel.Isotropic.Sigma(1, 1e-4 * d)
            )
        )
    try:
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(30)
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    except RuntimeError as exc:  # indeterminate: keep the unrefined structure
        logger.info("alignment: bundle adjustment failed (%s)", str(exc)[:80])
        result = values
    refined = {i: inverse(result.atPose3(X(i)).matrix()) for i in poses}
    for t in used:
        points[t] = result.atPoint3(L(t))
    return refined, _rms_px(refined, points, obs, cams[0], conf)


def _rms_px(
    poses: dict[int, np.ndarray],
    points: dict[int, np.ndarray],
    obs: list[Obs],
    cam: CameraCalibration,
    conf: AlignmentConfig,
) -> float:
    f = float(cam.model.K[0, 0])
    sq = [
        min(f * _reprojection_norm(P, points[t], xy), 10 * conf.max_reprojection_px)
        ** 2
        for i, P in poses.items()
        for t, (xy, _) in obs[i].items()
        if t in points
    ]
    return float(np.sqrt(np.mean(sq))) if sq else np.inf
