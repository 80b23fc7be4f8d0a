"""Marginal covariance of a keyframe pose in the fixed-lag window.

iSAM2's own `marginalCovariance` is slow on this problem: iSAM2 orders the keys of
each update's new factors last, so its root clique often holds the newest pose
together with every landmark seen at that keyframe (~150 variables), and the marginal
re-eliminates that dense clique (on a loaded 2-core machine: 48-70 ms mean per
keyframe, up to 225 ms; 0.2 ms when the root is small). Here the window's factors
are linearized at iSAM2's linearization point and eliminated with the pose ordered
last (COLAMD, constrained last): the same matrix to 1e-8 (tested against iSAM2's and
against `gtsam.Marginals`) for 14-34 ms mean there, still 0.5-0.7x of an iSAM2
update, hence `smoother.covariance` (off by default).
"""

from __future__ import annotations

import logging

import gtsam
import numpy as np

logger = logging.getLogger(__name__)


def pose_covariance(
    graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, key: int
) -> np.ndarray:
    """(6, 6) marginal covariance of the Pose3 `key` in GTSAM's tangent order
    (rotation rad, then position m, both in the body frame); NaN when the system is
    indeterminate."""
    try:
        marginal = graph.linearize(values).marginalMultifrontalBayesNet(
            gtsam.Ordering([key])
        )
        return np.linalg.inv(marginal.front().information())
    except (RuntimeError, np.linalg.LinAlgError) as exc:
        logger.debug("no marginal covariance for %s: %s", gtsam.Symbol(key), exc)
        return np.full((6, 6), np.nan)


def world_blocks(
    world_from_body: np.ndarray, covariance: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position covariance in the world frame, R Sigma_pp R^T (m^2), and the rotation
    covariance in the body frame (rad^2), of (N, 4, 4) poses and their (N, 6, 6)
    Pose3 covariances: (N, 3, 3) each. (GTSAM's position increment is R dt to first
    order.)"""
    R = world_from_body[:, :3, :3]
    position = R @ covariance[:, 3:, 3:] @ np.swapaxes(R, 1, 2)
    return position, covariance[:, :3, :3].copy()
