"""Where cam0/cam1 projection factors act: on X(k) through the written calibration
(`WrittenCameras`), or on camera poses C(k) whose calibration the window refines
(`calibration.Refinement`). Landmarks ask a `CameraProjections` for both the factor
and the latest body_from_cam of each camera (for gating and triangulation)."""

from __future__ import annotations

from typing import Protocol

import gtsam
import numpy as np

from frontend.types import CameraCalibration

from . import factors
from .factors import to_pose3


class CameraProjections(Protocol):
    def projection(
        self, k: int, j: int, cam: int, pixel: np.ndarray, noise: gtsam.noiseModel.Base
    ) -> gtsam.NonlinearFactor:
        """The projection factor of landmark j in camera `cam` at keyframe k."""
        ...

    def body_from_cams(self) -> list[np.ndarray]:
        """The latest body_from_cam (4, 4) of each camera."""
        ...


class WrittenCameras:
    """Projection factors on X(k) through the calibration as written."""

    def __init__(self, cameras: tuple[CameraCalibration, ...]):
        self.K = [factors.calibration(c) for c in cameras]
        self.body_from_cam = [to_pose3(c.body_from_cam) for c in cameras]
        self.matrices = [np.asarray(c.body_from_cam, float) for c in cameras]

    def projection(self, k, j, cam, pixel, noise) -> gtsam.NonlinearFactor:
        return factors.projection_factor(
            k, j, pixel, noise, self.K[cam], self.body_from_cam[cam]
        )

    def body_from_cams(self) -> list[np.ndarray]:
        return self.matrices
