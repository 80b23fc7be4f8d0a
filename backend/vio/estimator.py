"""The online estimator: start-up, tracking in segments, failure and re-initialization.

Frames arrive one by one. Before a segment starts, frames are buffered and the start
is tried at each keyframe: static (rest detected) or ground truth start at once; a
moving start runs the visual-inertial alignment over the buffered keyframes, the
buffer sliding (keyframes older than `init.alignment.max_window_s` before the newest
are dropped) until it succeeds; only after `give_up_s` is the approximate start used,
and it is reported as such. The buffered frames from the aligned keyframe on are then
replayed through a new smoother: that is the start-up latency.

While a segment tracks, the health monitor (`health.py`) watches the estimator's own
signals; a failure ends the segment and the run re-initializes the same way, starting
a new segment. A new segment's gauge (position and yaw, unobservable) continues from
the last healthy state of the previous one: a guess, so evaluation aligns each segment
on its own as well as the whole run.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import gtsam
import numpy as np

from frontend.contracts import FrameResult
from frontend.geometry import make_pose
from frontend.noise import ImuNoiseModel
from frontend.types import FrameStatus, Sequence

from .alignment import visual_inertial_alignment
from .assembly import Window, WindowConfig, open_window
from .config import PipelineConfig
from .factors import to_pose3
from .health import HealthMonitor
from .initialization import (
    InitConfig,
    InitialState,
    InitMode,
    aligned_state,
    bias_sigmas,
    frozen,
    initialize,
)
from .observations import KeyframeObservations
from .preintegration import integrate, largest_gap_s, preintegrate
from .smoother import State, VioSmoother
from .timing import CameraTiming
from .zupt import is_still

logger = logging.getLogger(__name__)

TRACKING, INITIALIZING, REINITIALIZING = "tracking", "initializing", "reinitializing"


@dataclass
class Segment:
    """A stretch of continuous tracking from one initialization."""

    id: int
    init_method: str  # static, visual_inertial, moving_approximate, ground_truth
    wait_start_t: float  # first frame of the (re)initialization buffer, seconds
    ready_t: float  # frame at which the initialization succeeded, seconds
    start_t: float  # first estimated state, seconds
    end_t: float  # last estimated state, seconds
    end_reason: str = "end_of_sequence"

    @property
    def latency_s(self) -> float:
        """Time from the start of the wait to the initialization."""
        return self.ready_t - self.wait_start_t


def _yaw(R: np.ndarray) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def continue_gauge(init: InitialState, last: State) -> InitialState:
    """The new segment placed at the previous one's last position and yaw (the
    yaw rotation leaves the body-frame covariance, loose about world z, unchanged)."""
    R0 = init.world_from_body[:3, :3]
    Rz = _rz(_yaw(last[0][:3, :3]) - _yaw(R0))
    return dataclasses.replace(
        init,
        world_from_body=make_pose(Rz @ R0, last[0][:3, 3]),
        velocity=Rz @ init.velocity,
    )


class Estimator:
    """Feeds usable frames to the smoothers and keeps the causal outputs."""

    def __init__(
        self,
        conf: PipelineConfig,
        seq: Sequence,
        noise: ImuNoiseModel,
        params: gtsam.PreintegrationCombinedParams,
        lag: float,
    ):
        self.conf, self.seq, self.noise = conf, seq, noise
        self.params, self.lag = params, lag
        self.window: Window | None = None  # of the segment tracking now
        self.finished: list[Window] = []  # windows of ended segments
        self.segments: list[Segment] = []
        self.health: HealthMonitor | None = None
        self.pending: list[FrameResult] = []
        self.replaying = False  # stepping the frames buffered while a start waited
        self.wait_start: float | None = None
        self.out_t: list[float] = []
        self.out_states: list[State] = []
        self.out_segment: list[int] = []
        self.kf_t: list[float] = []
        self.kf_states: list[State] = []
        self.kf_segment: list[int] = []
        self.kf_refs: list[tuple[VioSmoother, int]] = []  # (smoother, index) per kf
        self.kf_cov: list[np.ndarray] = []  # (6, 6) per kf, with smoother.covariance
        self.frame_log: list[tuple[float, int, str]] = []  # every frame: t, seg, status
        self.last: tuple[float, State] | None = None  # newest keyframe (time, state)
        # the running prediction from a keyframe: (its (time, state), end time, pim)
        self._prediction: (
            tuple[
                tuple[float, State],
                float,
                gtsam.PreintegratedCombinedMeasurements
                | gtsam.PreintegratedImuMeasurements,
            ]
            | None
        ) = None
        self.healthy: State | None = None  # last keyframe state that passed the checks
        # the refined calibration at that keyframe (None: not refined)
        self.healthy_calibration: tuple[gtsam.Pose3, gtsam.Cal3_S2] | None = None
        self.last_t: float | None = None  # newest frame fed to the smoother
        self.prev_obs: KeyframeObservations | None = None
        stamps = seq.images[0].timestamps if seq.images else None
        self.timing = CameraTiming(conf.timing, seq.cameras, stamps, seq.imu)
        self.offset = self.timing.offset  # td: placements and per-keyframe records
        self.use_stereo = (
            len(seq.cameras) > 1
            and conf.vision.use_stereo
            and conf.frontend.stereo.enabled
        )

    @property
    def smoother(self) -> VioSmoother | None:
        return self.window.smoother if self.window is not None else None

    @property
    def kf_td(self) -> list[float]:
        """The td the frames after each accepted keyframe were placed with, s."""
        return self.offset.recorded

    # --- stream --------------------------------------------------------------------

    def feed(self, frame: FrameResult) -> None:
        """One frame: tracked (status ok), or skipped by the frontend while the
        motion was slow (a frame between keyframes without observations: it gets
        the IMU's prediction, at the time the tracked frames are placed at)."""
        if frame.status == int(FrameStatus.SKIPPED):
            frame = dataclasses.replace(
                frame, timestamp=frame.timestamp + self.offset.place(frame.index)
            )
        elif self.timing.active:
            frame = self.timing.apply(frame)
        if self.window is not None:
            reason = self._interruption(frame)
            if reason is not None:
                self._end_segment(reason)
        if self.window is not None:
            self._step(frame)
        else:
            self._buffer(frame)

    def skip(self, t: float, status: str) -> None:
        """A frame with nothing to estimate from (no image, no IMU)."""
        self.frame_log.append((t, -1, status))

    def finish(self) -> None:
        """End of the stream: a start still waiting falls back to the approximate
        one (marked), and the last segment is closed."""
        if self.window is None and self.pending:
            logger.warning(
                "moving start: the sequence ended before the visual-inertial "
                "alignment succeeded; approximate start"
            )
            self._begin(self._approximate(), self.pending[-1].timestamp)
        if self.window is not None:
            self._close("end_of_sequence")

    # --- segments ------------------------------------------------------------------

    def _interruption(self, frame: FrameResult) -> str | None:
        """Reasons to end the segment before this frame: no images or no IMU for too
        long (the IMU alone is not trusted that far)."""
        rec = self.conf.recovery
        assert self.last_t is not None and self.last is not None
        if rec.enabled and frame.timestamp - self.last_t > rec.max_vision_gap_s:
            return "vision_gap"
        gap = largest_gap_s(self.seq.imu, self.last[0], frame.timestamp)
        if gap > self.conf.smoother.max_imu_gap_s:
            return "imu_gap"
        if rec.enabled and frozen(self.seq.imu.slice(self.last[0], frame.timestamp)):
            return "imu_frozen"  # samples keep coming, all the same: a stalled sensor
        return None

    def _end_segment(self, reason: str) -> None:
        logger.warning(
            "tracking lost at t=%.3f s (%s): re-initializing (segment %d ends)",
            self.last_t or 0.0,
            reason,
            len(self.segments) - 1,
        )
        self._close(reason)
        self.wait_start = None

    def _close(self, reason: str) -> None:
        assert self.window is not None
        seg = self.segments[-1]
        seg.end_reason = reason
        ours = [
            t for t, i in zip(self.out_t, self.out_segment, strict=True) if i == seg.id
        ]
        seg.end_t = ours[-1] if ours else seg.start_t
        self.finished.append(self.window)
        self.window, self.health, self.last, self.prev_obs = None, None, None, None

    def _init_config(self) -> InitConfig:
        """A re-initialization never insists on rest (init.mode static)."""
        conf = self.conf.init
        if self.segments and conf.mode is InitMode.STATIC:
            return dataclasses.replace(conf, mode=InitMode.AUTO)
        return conf

    def _approximate(self) -> InitialState:
        t = self.pending[0].timestamp
        return self._initialize(t)

    def _initialize(self, t: float) -> InitialState:
        conf, gt = self._init_config(), self.seq.ground_truth
        return initialize(conf, self.seq.imu, t, gt, self.noise)

    def _status(self) -> str:
        return REINITIALIZING if self.segments else INITIALIZING

    def _buffer(self, frame: FrameResult) -> None:
        conf, t = self._init_config(), frame.timestamp
        if not self.pending and not frame.keyframe:
            self.frame_log.append((t, -1, self._status()))
            return
        if self.wait_start is None:
            self.wait_start = t
        if not self.pending:  # the first keyframe of the buffer
            init = self._initialize(t)
            wants_alignment = conf.mode is InitMode.VISUAL_INERTIAL or (
                conf.mode is InitMode.AUTO and init.method == "moving_approximate"
            )
            self.pending.append(frame)
            if not wants_alignment:
                self._begin(init, t)
            return
        self.pending.append(frame)
        if not frame.keyframe:
            return
        self._slide(t)
        keyframes = [
            (f.timestamp, KeyframeObservations(f.ids, f.xy, f.xy_right))
            for f in self.pending
            if f.keyframe
        ]
        result = visual_inertial_alignment(
            conf.alignment,
            keyframes,
            self.seq.cameras,
            self.use_stereo,
            self.seq.imu,
            self.params,
            self.conf.smoother.substeps,
        )
        if result is not None:
            start = float(result.structure.times[0])
            logger.info(
                "moving start: visual-inertial alignment over %d keyframes "
                "(%.2f-%.2f s), scale %.3f, |v| %.2f m/s",
                len(result.structure.times),
                start,
                result.structure.times[-1],
                result.scale,
                np.linalg.norm(result.velocity),
            )
            self._drop_before(start)
            sigmas = bias_sigmas(conf.bias_prior, self.noise, gyro_estimated=True)
            self._begin(aligned_state(start, result, sigmas), t)
        elif t - self.wait_start > conf.alignment.give_up_s:
            logger.warning(
                "moving start: no visual-inertial alignment within %.1f s;"
                " approximate start (last resort)",
                conf.alignment.give_up_s,
            )
            self._begin(self._approximate(), t)

    def _slide(self, t: float) -> None:
        """Keep keyframes within max_window_s of the newest, and no IMU gap."""
        window = self.conf.init.alignment.max_window_s
        keys = [f.timestamp for f in self.pending if f.keyframe]
        start = keys[0]
        for a, b in zip(keys[:-1], keys[1:], strict=True):
            if largest_gap_s(self.seq.imu, a, b) > self.conf.smoother.max_imu_gap_s:
                start = b
        start = max([start] + [k for k in keys if k >= t - window][:1])
        self._drop_before(start)

    def _drop_before(self, start: float) -> None:
        status = self._status()
        for f in self.pending:
            if f.timestamp < start:
                self.frame_log.append((f.timestamp, -1, status))
        self.pending = [f for f in self.pending if f.timestamp >= start]

    def _begin(self, init: InitialState, ready_t: float) -> None:
        if self.finished and self.healthy is not None:
            init = continue_gauge(init, self.healthy)
        self.segments.append(
            Segment(
                len(self.segments),
                init.method,
                self.wait_start if self.wait_start is not None else init.t,
                ready_t,
                init.t,
                init.t,
            )
        )
        c = self.conf
        self.window = open_window(
            WindowConfig(
                smoother=c.smoother,
                vision=c.vision,
                zupt=c.zupt,
                calibration=c.calibration,
            ),
            self.lag,
            self.params,
            self.seq.imu,
            self.seq.cameras,
            init,
            self.offset.window_prior() if self.timing.estimate else None,
            self.offset.bounds(),
        )
        refined = self.window.calibration
        if self.finished and self.healthy_calibration is not None and refined:
            # a new segment starts from the calibration of the last healthy
            # keyframe, not from what a failing window did to it
            refined.carry(*self.healthy_calibration)
        self.health = HealthMonitor(self.conf.recovery, init.t, self.lag)
        pending, self.pending = self.pending, []
        self.last_t = None
        first_out, first_kf = len(self.out_t), len(self.kf_t)
        window = self.window
        # the buffered frames were placed (t_cam + td) as they came, with one td: it
        # stays until the last of them, so that each keyframe's recorded td is what
        # the frames after it were placed with (the COLMAP export inverts with it)
        self.replaying = True
        try:
            for frame in pending:
                if self.window is None:  # failed again while replaying
                    self._buffer(frame)
                else:
                    self._step(frame)
        finally:
            self.replaying = False
        if self.window is window:
            if (
                window.td is not None
                and len(self.kf_t) > first_kf
                and self.kf_t[-1] == pending[-1].timestamp
            ):  # the buffer ended with a keyframe: the frames to come follow it
                self.offset.follow(window.td.td)
                self.offset.amend_record()
            self._report_at_ready(first_out, first_kf)

    def _report_at_ready(self, first_out: int, first_kf: int) -> None:
        """The frames buffered while the start waited are reported as estimated once
        it is ready (after their replay), not as each was first estimated during
        the replay: no estimate of them existed before that moment, and at that
        moment the window holds all of them (the first keyframes of a fresh window
        rest on the IMU alone until landmarks are placed). Their covariances are
        read again at that moment, to go with those states."""
        assert self.window is not None
        last: tuple[float, State] | None = None
        j = first_kf
        for i in range(first_out, len(self.out_t)):
            t = self.out_t[i]
            if j < len(self.kf_t) and self.kf_t[j] == t:  # a keyframe
                smoother, k = self.kf_refs[j]
                state = smoother.state(k)
                self.kf_states[j] = state
                if self.conf.smoother.covariance:
                    self.kf_cov[j] = smoother.covariance(k)
                last = (t, state)
                j += 1
            elif last is not None:  # between keyframes: IMU from the keyframe
                state = self._predict(last, t)
            else:
                continue
            self.out_states[i] = state

    # --- tracking ------------------------------------------------------------------

    def _step(self, frame: FrameResult) -> None:
        assert self.window is not None and self.health is not None
        window, smoother = self.window, self.window.smoother
        t, seg = frame.timestamp, len(self.segments) - 1
        if frame.keyframe:
            obs = KeyframeObservations(frame.ids, frame.xy, frame.xy_right)
            still = (
                self.prev_obs is not None
                and self.last is not None
                and is_still(
                    self.conf.zupt,
                    self.seq.cameras[0],
                    self.seq.imu,
                    self.prev_obs,
                    obs,
                    self.last[0],
                    t,
                )
            )
            td_placed = self.offset.placed_with(frame.index)
            if window.td is not None:
                window.td.placed_with(td_placed)
            k = smoother.add_keyframe(t, obs, still)
            state = smoother.state(k)
            reason = self.health.check(window.signals(k, len(obs.ids), still))
            if reason is not None:  # the failing keyframe stays out of the outputs
                self.last_t = t
                self._end_segment(reason)
                if k == 0:  # the start itself failed: starting again from this
                    # same frame would repeat it; the next keyframe starts anew
                    self.frame_log.append((t, -1, self._status()))
                    return
                self._buffer(frame)
                return
            self.healthy = state
            if window.calibration is not None:
                self.healthy_calibration = window.calibration.estimate()
            self.last, self.prev_obs = (t, state), obs
            if window.td is not None and not self.replaying:
                self.offset.follow(window.td.td)
            self.offset.record()  # the td of the frames after it
            self.kf_t.append(t)
            self.kf_states.append(state)
            self.kf_segment.append(seg)
            self.kf_refs.append((smoother, k))
            if self.conf.smoother.covariance:
                self.kf_cov.append(smoother.covariance(k))
        else:  # between keyframes: IMU prediction from the newest keyframe (causal)
            if self.last is None:
                self.frame_log.append((t, -1, self._status()))
                return
            state = self._predict(self.last, t)
        self.last_t = t
        self.out_t.append(t)
        self.out_states.append(state)
        self.out_segment.append(seg)
        self.frame_log.append((t, seg, TRACKING))

    def _predict(self, last: tuple[float, State], t: float) -> State:
        """The state at t by IMU prediction from a keyframe's (time, state).

        Frames come in time order: the preintegration from the keyframe to the
        previous frame is extended to t rather than redone (it only adds a knot at
        each frame time on the same interpolated signal)."""
        T, v, bias = last[1]
        pred = self._prediction
        if pred is not None and pred[0] is last and pred[1] <= t:
            pim = pred[2]
            integrate(pim, self.seq.imu, pred[1], t, self.conf.smoother.substeps)
        else:
            pim = preintegrate(
                self.params, self.seq.imu, last[0], t, bias, self.conf.smoother.substeps
            )
        self._prediction = (last, t, pim)
        nav = pim.predict(gtsam.NavState(to_pose3(T), v), bias)
        return nav.pose().matrix(), nav.velocity(), bias
