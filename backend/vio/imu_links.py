"""How consecutive keyframes are joined by the IMU: one class per factor type and
bias model (`SmootherConfig.bias_model` x `imu_factor`), chosen by `imu_link`.

Each link owns the map keyframe -> bias key B(.) it uses and adds, per keyframe
interval, the IMU factor and whatever the bias model needs (a new bias key, a
random-walk between-factor, or nothing when the key is shared). `combined` says
which preintegration the link consumes (`preintegration.preintegrate(combined=)`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B

from frontend.config import StrEnum

from . import factors


class BiasModel(StrEnum):
    RANDOM_WALK = "random_walk"
    CONSTANT = "constant"


class ImuFactorType(StrEnum):
    COMBINED = "combined"
    IMU = "imu"


Wrap = Callable[[gtsam.NonlinearFactor, int, int], gtsam.NonlinearFactor]
"""Applied to each IMU factor joining keyframes (i, j)."""


def unwrapped(factor: gtsam.NonlinearFactor, i: int, j: int) -> gtsam.NonlinearFactor:
    return factor


class ImuLink(ABC):
    """Joins keyframe k-1 to k; see the module docstring."""

    combined = False

    def __init__(self, random_walk: np.ndarray):
        self.random_walk = random_walk  # (6,) accel then gyro, per sqrt(s)
        self.bias_of: dict[int, int] = {}  # keyframe -> index of its bias key

    def start(self, k: int) -> None:
        """Keyframe k opens a window (its bias key B(k) gets a prior elsewhere)."""
        self.bias_of[k] = k

    def _new_key(self, k, t, bias, values, stamps) -> None:
        self.bias_of[k] = k
        values.insert(B(k), bias)
        stamps[B(k)] = t

    @abstractmethod
    def link(
        self,
        k: int,
        t: float,
        t_of_key: float,
        pim,
        bias: gtsam.imuBias.ConstantBias,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        stamps: dict[int, float],
        wrap: Wrap = unwrapped,
    ) -> None:
        """Factors from k-1 to k at time t; `t_of_key` is the time of the keyframe
        whose bias key k-1 uses; `bias` is k-1's estimate (the new key's guess);
        `wrap` is applied to the IMU factor (e.g. for td as a state)."""


class CombinedRandomWalk(ImuLink):
    """One bias per keyframe; CombinedImuFactor carries the random walk."""

    combined = True

    def link(
        self, k, t, t_of_key, pim, bias, graph, values, stamps, wrap=unwrapped
    ) -> None:
        self._new_key(k, t, bias, values, stamps)
        graph.add(wrap(factors.combined_imu_factor(k - 1, k, pim), k - 1, k))


class RandomWalkBetween(ImuLink):
    """One bias per keyframe; ImuFactor on k-1's bias and a between-factor with the
    random walk accumulated since that bias key's time."""

    def link(
        self, k, t, t_of_key, pim, bias, graph, values, stamps, wrap=unwrapped
    ) -> None:
        prev = self.bias_of[k - 1]
        self._new_key(k, t, bias, values, stamps)
        graph.add(wrap(factors.imu_factor(k - 1, k, prev, pim), k - 1, k))
        span = t - t_of_key
        graph.add(factors.bias_between(prev, k, self.random_walk * np.sqrt(span)))


class ConstantPerSegment(RandomWalkBetween):
    """One bias shared by the keyframes of a `segment_s` segment (constant across
    the window); segments are joined by the random walk."""

    def __init__(self, random_walk: np.ndarray, segment_s: float):
        super().__init__(random_walk)
        self.segment_s = segment_s

    def link(
        self, k, t, t_of_key, pim, bias, graph, values, stamps, wrap=unwrapped
    ) -> None:
        prev = self.bias_of[k - 1]
        if t - t_of_key < self.segment_s:  # same segment: share B(prev)
            self.bias_of[k] = prev
            stamps[B(prev)] = t  # still in use: not marginalized yet
            graph.add(wrap(factors.imu_factor(k - 1, k, prev, pim), k - 1, k))
            return
        super().link(k, t, t_of_key, pim, bias, graph, values, stamps, wrap)


def imu_link(
    bias_model: BiasModel,
    factor: ImuFactorType,
    params: gtsam.PreintegrationCombinedParams,
    segment_s: float,
) -> ImuLink:
    """The link for a config; the random walk comes from the noise parameters."""
    random_walk = np.sqrt(
        np.concatenate(
            [
                np.diag(params.getBiasAccCovariance()),
                np.diag(params.getBiasOmegaCovariance()),
            ]
        )
    )
    if bias_model is BiasModel.CONSTANT:
        return ConstantPerSegment(random_walk, segment_s)
    if factor is ImuFactorType.COMBINED:
        return CombinedRandomWalk(random_walk)
    return RandomWalkBetween(random_walk)
