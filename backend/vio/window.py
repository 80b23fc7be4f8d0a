"""What a keyframe state contributes to the smoother's window: one small interface.

The window solver (`smoother.VioSmoother`) owns the core states of each keyframe,
X(k) pose, V(k) velocity and the bias keys B(.), and the IMU factors between them.
Everything else a keyframe brings is a `Contributor`: the landmarks and their
projection factors (`landmarks.Landmarks`), the clock offset's state D(k)
(`td_state.TdStates`), cam0's calibration E(0), K(0), C(k) (`calibration.Refinement`).
A new kind of keyframe state is one more contributor; the solver does not change.

At each keyframe the solver calls, in this order and for every contributor in the
window's order:

1. `to_image_state` - where X(k), V(k) are taken: at the images' time (identity
   unless the contributor moves the state in time, as the td state does);
2. `wrap_imu_factor` - each IMU factor joining two keyframes, e.g. evaluated at
   states moved in time;
3. `begin` (a window's first keyframe, and again after a reset) - shared variables
   and their priors; `keyframe` - this keyframe's factors, values and the times by
   which the fixed-lag smoother marginalizes them (a `GraphDelta`);
4. after the update: `read` - the new estimate; `from_image_state` maps a solved
   X(k), V(k) back to the keyframe's output time.

On a window reset `restarted` comes first, then `begin` and `keyframe` with no
observations. The batch solve asks each for the initial values of its keys
(`batch_initial`) and gives it the solution (`take_batch`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import gtsam
import numpy as np

from .observations import KeyframeObservations


@dataclass
class GraphDelta:
    """Factors, values and key times one keyframe adds to the window."""

    graph: gtsam.NonlinearFactorGraph = field(
        default_factory=gtsam.NonlinearFactorGraph
    )
    values: gtsam.Values = field(default_factory=gtsam.Values)
    stamps: dict[int, float] = field(default_factory=dict)
    """key -> the time the fixed-lag smoother marginalizes it after, seconds."""

    def add(self, factor: gtsam.NonlinearFactor) -> None:
        self.graph.add(factor)

    def insert(self, key: int, value: object, t: float) -> None:
        """A new variable, kept while `t` is inside the window."""
        self.values.insert(key, value)  # type: ignore[call-overload]
        self.stamps[key] = t

    def extend(self, other: GraphDelta) -> None:
        self.graph.push_back(other.graph)
        self.values.insert(other.values)
        self.stamps.update(other.stamps)


class WindowView(Protocol):
    """What a contributor may read of the window's keyframes."""

    def time(self, k: int) -> float:
        """Keyframe k's time (its placement in the IMU clock), seconds."""
        ...

    def image_pose(self, k: int) -> np.ndarray:
        """Keyframe k's world_from_body (4, 4) at its images' time: X(k)'s value."""
        ...


@dataclass(frozen=True)
class KeyframeContext:
    """One keyframe as the solver hands it to the contributors."""

    k: int
    t: float  # its time, seconds
    world_from_body: np.ndarray  # (4, 4) X(k)'s initial value
    first: bool  # opens the window: priors rather than links to k - 1
    obs: KeyframeObservations | None  # None: a window reset (priors only)
    gate_px: float  # reprojection gate of known landmarks' observations
    oldest_t: float  # keyframes older than this may leave with this update, s
    window: WindowView


class Contributor:
    """A family of keyframe variables and factors (see the module docstring). Each
    hook does nothing by default; override what the family needs."""

    def begin(self, t: float, delta: GraphDelta) -> None:
        """A window opens at time t: shared variables and their priors."""

    def restarted(self) -> None:
        """The window was reset: forget what only the old window held."""

    def to_image_state(
        self,
        k: int,
        t: float,
        world_from_body: np.ndarray,
        velocity: np.ndarray,
        bias: gtsam.imuBias.ConstantBias,
    ) -> tuple[np.ndarray, np.ndarray]:
        """X(k), V(k)'s initial values from the state predicted at time t."""
        return world_from_body, velocity

    def wrap_imu_factor(
        self, factor: gtsam.NonlinearFactor, i: int, j: int
    ) -> gtsam.NonlinearFactor:
        """The IMU factor joining keyframes i and j as the window should hold it."""
        return factor

    def keyframe(self, kf: KeyframeContext, delta: GraphDelta) -> None:
        """Keyframe kf.k's variables and factors."""

    def read(self, est: gtsam.Values, k: int) -> None:
        """The window's estimate after keyframe k's update."""

    def from_image_state(
        self,
        k: int,
        world_from_body: np.ndarray,
        velocity: np.ndarray,
        est: gtsam.Values,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Keyframe k's output state from X(k), V(k) of a solution `est`."""
        return world_from_body, velocity

    def batch_initial(self, initial: gtsam.Values, window: WindowView) -> None:
        """Set this family's keys of `initial` (a copy of every value added) to the
        latest estimates, for the batch solve."""

    def take_batch(self, result: gtsam.Values) -> None:
        """The batch solution."""
