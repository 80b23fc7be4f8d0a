"""`Sequence` + `PipelineConfig` -> trajectory (frontend, initialization, smoother)."""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing as mp
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gtsam
import numpy as np
from tqdm import tqdm

from frontend.noise import ImuNoiseModel
from frontend.tracking import FrameResult, FrontendStats, run_frontend
from frontend.types import FrameStatus, Sequence, Trajectory

from .alignment import visual_inertial_alignment
from .config import PipelineConfig
from .factors import to_pose3
from .initialization import InitialState, InitMode, aligned_state, initialize
from .noise_model import preintegration_params
from .preintegration import preintegrate
from .smoother import (
    KeyframeObservations,
    SmootherMode,
    SmootherStats,
    State,
    VioSmoother,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunResult:
    trajectory: Trajectory  # causal estimate at every processed frame
    keyframes: Trajectory  # causal keyframe states with velocity and biases
    # fixed-lag smoothed keyframe states (each as it left the window)
    smoothed: Trajectory
    batch: Trajectory | None  # batch (full smoothing) keyframe states, when computed
    landmarks: np.ndarray  # (N, 3) world points
    tracks_dir: tempfile.TemporaryDirectory  # holds tracks.npz until the run is written
    frontend: FrontendStats
    smoother: SmootherStats
    init_method: str
    lag_s: float
    timings_s: dict[str, float]

    @property
    def tracks_file(self) -> Path:
        """The frontend's `tracks.npz` (written by the frontend, never held here)."""
        return Path(self.tracks_dir.name) / "tracks.npz"


def _trim(seq: Sequence, start_s: float, max_duration_s: float | None) -> Sequence:
    if (max_duration_s is None and start_s <= 0) or not seq.images:
        return seq
    t0 = seq.images[0].timestamps[0] + start_s
    t1 = np.inf if max_duration_s is None else t0 + max_duration_s
    images = tuple(
        dataclasses.replace(
            s,
            timestamps=s.timestamps[keep],
            paths=tuple(p for p, k in zip(s.paths, keep, strict=True) if k),
        )
        for s in seq.images
        for keep in [(s.timestamps >= t0) & (s.timestamps <= t1)]
    )
    if len(images[0]) == 0:
        from frontend.errors import InputError

        raise InputError(
            f"{seq.root}: no images after start_s={start_s:g} s; use a smaller start_s"
        )
    return dataclasses.replace(seq, images=images)


def _is_still(
    conf: PipelineConfig,
    seq: Sequence,
    prev: KeyframeObservations,
    now: KeyframeObservations,
    t0: float,
    t1: float,
) -> bool:
    if not conf.zupt.enabled:
        return False
    _, a, b = np.intersect1d(prev.ids, now.ids, return_indices=True)
    if len(a) < 10:
        return False
    flow = (
        np.median(np.linalg.norm(prev.xy[a] - now.xy[b], axis=1))
        * seq.cameras[0].model.K[0, 0]
    )
    window = seq.imu.slice(t0, t1)
    return bool(
        flow < conf.zupt.max_flow_px
        and len(window) > 2
        and window.gyro.std(0).max() < conf.zupt.max_gyro_std
    )


def _stack(
    times: list[float],
    states: list[tuple[np.ndarray, np.ndarray, gtsam.imuBias.ConstantBias]],
) -> Trajectory:
    return Trajectory(
        np.asarray(times),
        np.stack([s[0] for s in states]),
        np.stack([s[1] for s in states]),
        np.stack([s[2].gyroscope() for s in states]),
        np.stack([s[2].accelerometer() for s in states]),
    )


def _frontend_process(conf, seq: Sequence, tracks_file: Path, queue) -> None:
    """Runs in a spawned process; the track table goes to a file, not the queue."""
    try:
        _, stats = run_frontend(
            conf, seq, lambda frame: queue.put(("frame", frame)), tracks_file
        )
        queue.put(("done", stats))
    except BaseException as exc:  # hand every failure to the parent, which re-raises
        queue.put(("error", exc))


def _frames(
    conf: PipelineConfig, seq: Sequence, tracks_file: Path
) -> Iterator[tuple[str, Any]]:
    """Frontend results as a stream: ("frame", FrameResult)..., then ("done", stats).

    With `parallel_frontend` the frontend runs in its own process (GTSAM holds the GIL,
    so a thread would not overlap), and the smoother consumes frames as they come.
    The whole-sequence track table is written to `tracks_file` by the frontend and
    never crosses into this process: the estimator's memory stays flat with length.
    """
    if not conf.parallel_frontend:
        frames: list[FrameResult] = []
        _, stats = run_frontend(conf.frontend, seq, frames.append, tracks_file)
        yield from (("frame", f) for f in frames)
        yield "done", stats
        return
    ctx = mp.get_context("spawn")
    queue = ctx.Queue(maxsize=64)
    proc = ctx.Process(
        target=_frontend_process,
        args=(conf.frontend, seq, tracks_file, queue),
        daemon=True,
    )
    proc.start()
    try:
        while True:
            kind, payload = queue.get()
            if kind == "error":
                raise payload
            yield kind, payload
            if kind == "done":
                break
    finally:
        proc.join(timeout=10)
        if proc.is_alive():
            proc.terminate()


class _Estimator:
    """Feeds usable frames to the smoother and keeps the causal outputs.

    A moving start (no rest at the first keyframe) buffers frames until the
    visual-inertial alignment of the buffered keyframes succeeds, then replays them:
    the first window's states are output once aligned (latency of that window only).
    """

    def __init__(self, conf: PipelineConfig, seq: Sequence, params, lag: float):
        self.conf, self.seq, self.params, self.lag = conf, seq, params, lag
        self.smoother: VioSmoother | None = None
        self.init: InitialState | None = None
        self.pending: list[FrameResult] = []
        self.fallback: InitialState | None = None  # if the alignment fails
        self.out_t: list[float] = []
        self.out_states: list[State] = []
        self.kf_t: list[float] = []
        self.kf_states: list[State] = []
        self.last: tuple[float, State] | None = None  # newest keyframe (time, state)
        self.prev_obs: KeyframeObservations | None = None
        self.use_stereo = (
            len(seq.cameras) > 1
            and conf.vision.use_stereo
            and conf.frontend.stereo.enabled
        )

    def feed(self, frame: FrameResult) -> None:
        if self.smoother is not None:
            self._step(frame)
        elif frame.keyframe or self.pending:
            self._start(frame)

    def finish(self) -> None:
        """End of the stream: a start still waiting for alignment falls back."""
        if self.smoother is None and self.pending:
            logger.warning(
                "moving start: the sequence ended before the visual-inertial "
                "alignment succeeded; approximate start"
            )
            self._begin(self.fallback)

    def _start(self, frame: FrameResult) -> None:
        conf, t = self.conf.init, frame.timestamp
        if not self.pending:  # the first keyframe
            init = initialize(conf, self.seq.imu, t, self.seq.ground_truth)
            wants_alignment = conf.mode is InitMode.VISUAL_INERTIAL or (
                conf.mode is InitMode.AUTO and init.method == "moving_approximate"
            )
            if not wants_alignment:
                self.pending.append(frame)
                self._begin(init)
                return
            self.fallback = init
        self.pending.append(frame)
        if not frame.keyframe:
            return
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
            logger.info(
                "moving start: visual-inertial alignment over %d keyframes (%.2f s), "
                "scale %.3f, |v| %.2f m/s",
                len(keyframes),
                keyframes[-1][0] - keyframes[0][0],
                result.scale,
                np.linalg.norm(result.velocity),
            )
            self._begin(aligned_state(keyframes[0][0], result))
        elif keyframes[-1][0] - keyframes[0][0] > conf.alignment.max_window_s:
            logger.warning(
                "moving start: no visual-inertial alignment within %.1f s;"
                " approximate start",
                conf.alignment.max_window_s,
            )
            self._begin(self.fallback)

    def _begin(self, init: InitialState | None) -> None:
        assert init is not None
        self.init = init
        self.smoother = VioSmoother(
            self.conf.smoother,
            self.conf.vision,
            self.conf.zupt,
            self.lag,
            self.params,
            self.seq.imu,
            self.seq.cameras,
            init,
        )
        pending, self.pending = self.pending, []
        for frame in pending:
            self._step(frame)

    def _step(self, frame: FrameResult) -> None:
        assert self.smoother is not None
        t = frame.timestamp
        if frame.keyframe:
            obs = KeyframeObservations(frame.ids, frame.xy, frame.xy_right)
            still = (
                self.prev_obs is not None
                and self.last is not None
                and _is_still(self.conf, self.seq, self.prev_obs, obs, self.last[0], t)
            )
            k = self.smoother.add_keyframe(t, obs, still)
            state = self.smoother.state(k)
            self.last, self.prev_obs = (t, state), obs
            self.kf_t.append(t)
            self.kf_states.append(state)
        else:  # between keyframes: IMU prediction from the newest keyframe (causal)
            if self.last is None:
                return
            T, v, bias = self.last[1]
            pim = preintegrate(
                self.params,
                self.seq.imu,
                self.last[0],
                t,
                bias,
                self.conf.smoother.substeps,
            )
            nav = pim.predict(gtsam.NavState(to_pose3(T), v), bias)
            state = (nav.pose().matrix(), nav.velocity(), bias)
        self.out_t.append(t)
        self.out_states.append(state)


def run(conf: PipelineConfig, seq: Sequence, noise: ImuNoiseModel) -> RunResult:
    """Estimate the trajectory of a sequence."""
    start = time.perf_counter()
    seq = _trim(seq, conf.start_s, conf.max_duration_s)
    lag = conf.smoother.lag_s or noise.suggested_lag_s or 3.0
    params = preintegration_params(conf.noise, noise)
    est = _Estimator(conf, seq, params, lag)
    backend_s = 0.0
    fstats, first_ok, last_ok = None, None, None  # times of usable frames
    tracks_dir = tempfile.TemporaryDirectory(prefix="mobivio-tracks-")
    frames = _frames(conf, seq, Path(tracks_dir.name) / "tracks.npz")
    for kind, payload in tqdm(
        frames, desc="estimate", unit="frame", disable=None, leave=False
    ):
        if kind == "done":
            fstats = payload
            break
        frame: FrameResult = payload
        if frame.status != int(FrameStatus.OK):
            continue
        first_ok = frame.timestamp if first_ok is None else first_ok
        last_ok = frame.timestamp
        tick = time.perf_counter()
        est.feed(frame)
        backend_s += time.perf_counter() - tick
    tick = time.perf_counter()
    est.finish()
    backend_s += time.perf_counter() - tick
    smoother, init, kf_t = est.smoother, est.init, est.kf_t
    assert fstats is not None
    if smoother is None or len(kf_t) < 2:
        from frontend.errors import InputError

        raise InputError(
            f"{seq.root}: fewer than 2 usable keyframes; nothing to estimate"
        )
    assert init is not None
    frontend_s = fstats.ms_per_frame * fstats.num_frames / 1e3
    backend_start = time.perf_counter()
    batch = None
    if conf.smoother.mode is SmootherMode.BATCH or conf.smoother.also_batch:
        solution = smoother.batch_solution()
        ks = sorted(solution)
        batch = _stack([smoother.times[k] for k in ks], [solution[k] for k in ks])
    backend_s += time.perf_counter() - backend_start
    trajectory = _stack(est.out_t, est.out_states)
    if conf.smoother.mode is SmootherMode.BATCH and batch is not None:
        trajectory = batch  # offline: the smoothed keyframe trajectory is the product
    landmarks = (
        np.array(list(smoother.points.values()))
        if smoother.points
        else np.empty((0, 3))
    )
    total = time.perf_counter() - start
    assert first_ok is not None and last_ok is not None
    span = float(last_ok - first_ok)
    timings = {
        "frontend_s": frontend_s,
        "backend_s": backend_s,
        "total_s": total,
        "sequence_s": span,
        "real_time_factor": span / total if total > 0 else float("inf"),
    }
    return RunResult(
        trajectory,
        _stack(kf_t, est.kf_states),
        _stack(kf_t, [smoother.state(k) for k in range(len(kf_t))]),
        batch,
        landmarks,
        tracks_dir,
        fstats,
        smoother.stats,
        init.method,
        float(lag),
        timings,
    )
