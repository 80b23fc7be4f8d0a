"""Camera projection with lens distortion (OpenCV conventions, pixel centres at
integers)."""

from __future__ import annotations

import cv2
import numpy as np

from .types import CameraModel, DistortionModel


def project(model: CameraModel, points_cam: np.ndarray) -> np.ndarray:
    """Points (N, 3) in the camera frame (z forward) -> distorted pixels (N, 2)."""
    pts = np.ascontiguousarray(points_cam, dtype=np.float64).reshape(-1, 1, 3)
    zero = np.zeros(3)
    if model.distortion_model is DistortionModel.EQUIDISTANT:
        uv, _ = cv2.fisheye.projectPoints(
            pts, zero, zero, model.K, model.distortion_coeffs
        )
    else:
        uv, _ = cv2.projectPoints(pts, zero, zero, model.K, _cv_dist(model))
    return uv.reshape(-1, 2)


def undistort_points(model: CameraModel, uv: np.ndarray) -> np.ndarray:
    """Distorted pixels (N, 2) -> normalized image coordinates (N, 2) at z = 1."""
    pts = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 1, 2)
    if model.distortion_model is DistortionModel.EQUIDISTANT:
        xy = cv2.fisheye.undistortPoints(pts, model.K, model.distortion_coeffs)
    else:
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
        if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4
            xy = cv2.undistortPointsIter(
                pts, model.K, _cv_dist(model), None, None, criteria
            )
        else:  # OpenCV 5 folded the iterative variant into undistortPoints
            xy = cv2.undistortPoints(pts, model.K, _cv_dist(model), criteria=criteria)
    return xy.reshape(-1, 2)


def unproject(model: CameraModel, uv: np.ndarray) -> np.ndarray:
    """Distorted pixels (N, 2) -> unit bearing vectors (N, 3) in the camera frame."""
    xy = undistort_points(model, uv)
    rays = np.hstack([xy, np.ones((len(xy), 1))])
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def pixel_grid(model: CameraModel) -> np.ndarray:
    """(H*W, 2) pixel coordinates of every pixel centre, row-major."""
    u, v = np.meshgrid(np.arange(model.width), np.arange(model.height))
    return np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64)


def _cv_dist(model: CameraModel) -> np.ndarray:
    if model.distortion_model is DistortionModel.NONE:
        return np.zeros(4)
    return model.distortion_coeffs
