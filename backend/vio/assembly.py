"""One segment's window: the solver and the contributors the config asks for.

The landmarks always contribute; the clock offset's state D(k) when td is estimated
(`timing.estimate_td`); cam0's calibration when it is refined (`calibration.refine`),
and then the landmarks' projection factors act on its camera poses. The order is
the order of their hooks (`window.py`): calibration, td, landmarks.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from frontend.types import CameraCalibration, ImuSamples

from .calibration import CalibrationConfig, CalibrationRefinement, Refinement
from .health import KeyframeSignals
from .initialization import InitialState
from .landmarks import Landmarks, VisionConfig
from .smoother import SmootherConfig, VioSmoother, WindowInputs
from .td_state import TdStates
from .window import Contributor
from .zupt import ZuptConfig


@dataclass(frozen=True, kw_only=True)
class WindowConfig:
    """The config slices a window is built from (`PipelineConfig`'s fields)."""

    smoother: SmootherConfig
    vision: VisionConfig
    zupt: ZuptConfig
    calibration: CalibrationConfig


@dataclass
class Window:
    """One segment's solver and its contributors."""

    smoother: VioSmoother
    landmarks: Landmarks
    td: TdStates | None  # the clock offset's state, when estimated
    calibration: Refinement | None  # cam0's calibration, when refined

    def signals(self, k: int, num_tracks: int, still: bool) -> KeyframeSignals:
        """Keyframe k's signals for the health monitor (after its update), with the
        number of features tracked into it and whether the device rested."""
        _, v, b = self.smoother.state(k)
        counts = self.landmarks.counts
        return KeyframeSignals(
            self.smoother.times[k],
            v,
            b.accelerometer(),
            b.gyroscope(),
            counts.known,
            counts.rejected,
            counts.factors,
            self.smoother.reset,
            num_tracks,
            still,
        )

    def calibration_summary(self) -> dict | None:
        """The refined calibration with its posterior sigmas in the final window
        (None: not refined)."""
        if self.calibration is None:
            return None
        return self.calibration.summary(*self.smoother.window_factors())


def open_window(
    conf: WindowConfig,
    lag_s: float,
    params: gtsam.PreintegrationCombinedParams,
    imu: ImuSamples,
    cameras: tuple[CameraCalibration, ...],
    init: InitialState,
    td_prior: tuple[float, float] | None,
    td_bound: tuple[float, float] | None = None,
) -> Window:
    """A new window from `init`; td_prior (td, sigma) in seconds makes the clock
    offset a state (None: frames stay where they were placed), td_bound (center,
    span) its limits."""
    refine = conf.calibration.refine is not CalibrationRefinement.OFF
    calibration = Refinement(conf.calibration, cameras) if refine else None
    landmarks = Landmarks(conf.vision, cameras, calibration)
    td = (
        TdStates(
            td_prior,
            conf.smoother.td_random_walk_s,
            imu,
            np.asarray(params.n_gravity),
            td_bound,
        )
        if td_prior is not None
        else None
    )
    contributors: list[Contributor] = [c for c in (calibration, td) if c is not None]
    smoother = VioSmoother(
        WindowInputs(
            conf=conf.smoother,
            zupt=conf.zupt,
            lag_s=lag_s,
            params=params,
            imu=imu,
            init=init,
            gate_px=conf.vision.max_reprojection_error_px,
            contributors=(*contributors, landmarks),
        )
    )
    return Window(smoother, landmarks, td, calibration)
