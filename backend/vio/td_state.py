"""The clock offset td as a keyframe state of the window (`timing.estimate_td`).

One variable D(k) per keyframe, a slow random walk from keyframe to keyframe
(`SmootherConfig.td_random_walk_s`) from a prior at the window's first keyframe
(`frontend.clock.TimeOffset.window_prior`). X(k), V(k) are the body's state at the
images' time; the IMU factors take them back to the keyframe's placement time
(`time_offset.offset_imu_factor`, the math and its approximations). The frame
placement rules are `frontend.clock`'s; this object only holds the window's state.
"""

from __future__ import annotations

import gtsam
import numpy as np

from frontend.types import ImuSamples

from . import time_offset
from .time_offset import Placement
from .window import Contributor, GraphDelta, KeyframeContext, WindowView


class TdStates(Contributor):
    """D(k) of one window, the placement of each keyframe and the latest estimate."""

    def __init__(
        self,
        prior: tuple[float, float],
        random_walk_s: float,
        imu: ImuSamples,
        gravity: np.ndarray,
        bound: tuple[float, float] | None = None,
    ):
        """prior: (td, sigma) in seconds; random_walk_s: s per sqrt(s); bound:
        (center, span) in seconds, td's limits (`time_offset.td_bound`)."""
        self.prior_sigma_s = prior[1]
        self.bound = bound
        self.at_bound = 0  # keyframes whose estimate reached the bound
        self.random_walk_s = random_walk_s
        self.imu, self.gravity = imu, gravity
        self.td = prior[0]  # latest estimate, s
        self.tds: dict[int, float] = {}  # keyframe -> its td estimate, s
        self.placements: dict[int, Placement] = {}
        self._next_placed: float = 0.0

    def placed_with(self, td_s: float) -> None:
        """The td the next keyframe's frame was placed with (set before adding it)."""
        self._next_placed = td_s

    def to_image_state(self, k, t, world_from_body, velocity, bias):
        motion = time_offset.body_motion(
            self.imu, t, bias, world_from_body, self.gravity
        )
        self.placements[k] = Placement(self._next_placed, motion)
        return time_offset.image_state(
            world_from_body, velocity, self.placements[k], self.td
        )

    def wrap_imu_factor(self, factor, i, j):
        return time_offset.offset_imu_factor(
            factor, {i: self.placements[i], j: self.placements[j]}
        )

    def keyframe(self, kf: KeyframeContext, delta: GraphDelta) -> None:
        """D(k) at the latest estimate: with the prior at a window's first keyframe,
        else the random walk from k - 1."""
        k = kf.k
        if kf.first:
            delta.add(time_offset.td_prior(k, self.td, self.prior_sigma_s))
        else:
            dt = kf.t - kf.window.time(k - 1)
            sigma = self.random_walk_s * np.sqrt(dt)
            delta.add(time_offset.td_between(k - 1, k, sigma))
        if self.bound is not None:
            delta.add(time_offset.td_bound(k, *self.bound))
        delta.insert(time_offset.td_key(k), time_offset.td_value(self.td), kf.t)
        self.tds[k] = self.td

    def read(self, est: gtsam.Values, k: int) -> None:
        self.td = time_offset.td_of(est, k)
        if self.bound is not None:
            center, span = self.bound
            # within the wall's give (a sigma of excess), the estimate is at it
            self.at_bound += abs(self.td - center) > span - time_offset.BOUND_SIGMA_S

    def from_image_state(self, k, world_from_body, velocity, est):
        self.tds[k] = time_offset.td_of(est, k)
        return time_offset.imu_state(
            world_from_body, velocity, self.placements[k], self.tds[k]
        )

    def batch_initial(self, initial: gtsam.Values, window: WindowView) -> None:
        for k, td in self.tds.items():
            key = time_offset.td_key(k)
            if initial.exists(key):
                initial.update(key, time_offset.td_value(td))
