"""`Sequence` + `PipelineConfig` -> trajectory (frontend, initialization, smoother)."""

from __future__ import annotations

import dataclasses
import logging
import os
import queue as queue_module
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gtsam
import numpy as np
from tqdm import tqdm

from frontend.contracts import FrameResult, FrontendStats
from frontend.errors import InputError
from frontend.noise import ImuNoiseModel
from frontend.process import child_context, starting_child
from frontend.tracking.tracker import run_frontend
from frontend.tracking.worker import frontend_process
from frontend.types import FrameStatus, Sequence, Trajectory

from .assembly import Window
from .config import PipelineConfig
from .estimator import Estimator, Segment
from .noise_model import preintegration_params
from .smoother import SmootherMode, SmootherStats

__all__ = ["RunResult", "run"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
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
    init_method: str  # of the first segment
    lag_s: float
    timings_s: dict[str, float]
    segments: list[Segment]  # continuous tracking stretches, in order
    # segment id of each row of `trajectory` and of `keyframes`/`smoothed`
    trajectory_segment: np.ndarray  # (N,) int
    keyframe_segment: np.ndarray  # (K,) int
    # every frame the frontend delivered: time, segment (-1: none) and status
    # (tracking, initializing, reinitializing, no_image, no_imu)
    frame_log: list[tuple[float, int, str]]
    keyframe_td: np.ndarray  # (K,) camera-IMU clock offset at each keyframe, s
    # (K, 6, 6) marginal covariance of each keyframe pose of `keyframes` (GTSAM's
    # Pose3 tangent: rotation rad, position m, body frame; NaN where indeterminate);
    # None unless smoother.covariance
    keyframe_covariance: np.ndarray | None = None
    td_estimated: bool = False  # keyframe_td is the smoother's estimate
    readout_s: float = 0.0  # the rolling-shutter readout the run corrected for
    shutter_stamp: str = "middle_row"  # what cam0's stamps name (frontend.clock)
    td_at_bound_keyframes: int = 0  # keyframes whose td estimate reached its bound
    # the refined calibration of the last segment (`Refinement.summary`); None: as
    # written
    calibration: dict | None = None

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
        raise InputError(
            f"{seq.root}: no images after start_s={start_s:g} s; use a smaller start_s"
        )
    return dataclasses.replace(seq, images=images)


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
    ctx = child_context()
    queue = ctx.Queue(maxsize=64)
    proc = ctx.Process(
        target=frontend_process,
        args=(
            conf.frontend,
            seq,
            tracks_file,
            queue,
            os.getpid(),
            conf.frontend_threads,
        ),
        daemon=True,
    )
    with starting_child():  # works from `python -` and unguarded scripts
        proc.start()
    try:
        while True:
            try:
                kind, payload = queue.get(timeout=5.0)
            except queue_module.Empty:
                if proc.is_alive():
                    continue
                raise RuntimeError(
                    f"the frontend process died (exit code {proc.exitcode})"
                ) from None
            if kind == "error":
                raise payload
            yield kind, payload
            if kind == "done":
                break
    except GeneratorExit:  # the consumer is done with the stream
        raise
    except BaseException:
        proc.terminate()  # it may be blocked on a full queue
        raise
    finally:
        proc.join(timeout=10)
        if proc.is_alive():
            proc.terminate()


def _merged_stats(windows: list[Window]) -> SmootherStats:
    out = SmootherStats()
    for w in windows:
        st = w.smoother.stats
        out.num_keyframes += st.num_keyframes
        out.num_landmarks += w.landmarks.num_created
        out.num_vision_factors += w.landmarks.num_factors
        out.recoveries.update(st.recoveries)
        out.zupt_keyframes += st.zupt_keyframes
        out.update_ms.extend(st.update_ms)
        out.covariance_ms.extend(st.covariance_ms)
    return out


def _covered(seq: Sequence, t: float) -> bool:
    ts = seq.imu.timestamps
    return bool(len(ts) > 1 and ts[0] <= t <= ts[-1])


def run(
    conf: PipelineConfig,
    seq: Sequence,
    noise: ImuNoiseModel,
    work_dir: Path | None = None,
) -> RunResult:
    """Estimate the trajectory of a sequence (temporaries in `work_dir`, else the
    system's temporary folder)."""
    start, cpu_start = time.perf_counter(), time.process_time()
    seq = _trim(seq, conf.start_s, conf.max_duration_s)
    lag = conf.smoother.lag_s or noise.suggested_lag_s or 3.0
    params = preintegration_params(conf.noise, noise)
    est = Estimator(conf, seq, noise, params, lag)
    backend_s = 0.0
    fstats, first_ok, last_ok = None, None, None  # times of usable frames
    tracks_dir = tempfile.TemporaryDirectory(prefix="mobivio-tracks-", dir=work_dir)
    frames = _frames(conf, seq, Path(tracks_dir.name) / "tracks.npz")
    for kind, payload in tqdm(
        frames, desc="estimate", unit="frame", disable=None, leave=False
    ):
        if kind == "done":
            fstats = payload
            break
        frame: FrameResult = payload
        if frame.status not in (int(FrameStatus.OK), int(FrameStatus.SKIPPED)):
            est.skip(frame.timestamp, "no_image")
            continue
        if not _covered(seq, frame.timestamp):
            est.skip(frame.timestamp, "no_imu")
            continue
        first_ok = frame.timestamp if first_ok is None else first_ok
        last_ok = frame.timestamp
        tick = time.perf_counter()
        est.feed(frame)
        backend_s += time.perf_counter() - tick
    tick = time.perf_counter()
    est.finish()
    backend_s += time.perf_counter() - tick
    assert fstats is not None
    windows, kf_t = est.finished, est.kf_t
    if not windows or len(kf_t) < 2:
        raise InputError(
            f"{seq.root}: fewer than 2 usable keyframes; nothing to estimate"
        )
    frontend_s = fstats.ms_per_frame * fstats.num_frames / 1e3
    backend_start = time.perf_counter()
    # the fixed-lag calibration, unless the batch solution is the product
    calibration = (
        None
        if conf.smoother.mode is SmootherMode.BATCH
        else windows[-1].calibration_summary()
    )
    batch = None
    if conf.smoother.mode is SmootherMode.BATCH or conf.smoother.also_batch:
        batch_t, batch_states, batch_segment = [], [], []
        for i, window in enumerate(windows):
            sm = window.smoother
            solution = sm.batch_solution()
            accepted = {k for s, k in est.kf_refs if s is sm}
            for k in sorted(set(solution) & accepted):
                batch_t.append(sm.times[k])
                batch_states.append(solution[k])
                batch_segment.append(i)
        batch = _stack(batch_t, batch_states)
    backend_s += time.perf_counter() - backend_start
    trajectory = _stack(est.out_t, est.out_states)
    trajectory_segment = np.asarray(est.out_segment, dtype=int)
    if conf.smoother.mode is SmootherMode.BATCH and batch is not None:
        trajectory = batch  # offline: the smoothed keyframe trajectory is the product
        trajectory_segment = np.asarray(batch_segment, dtype=int)
    points = [p for w in windows for p in w.landmarks.points.values()]
    landmarks = np.array(points) if points else np.empty((0, 3))
    total = time.perf_counter() - start
    assert first_ok is not None and last_ok is not None
    span = float(last_ok - first_ok)
    timings = {
        "frontend_s": frontend_s,
        "backend_s": backend_s,
        "total_s": total,
        "sequence_s": span,
        "real_time_factor": span / total if total > 0 else float("inf"),
        # CPU seconds: the frontend's process, and this one (the estimator; the
        # frontend too when it is not parallel), and both per second of sequence
        "frontend_cpu_s": fstats.cpu_s,
        "estimator_cpu_s": time.process_time() - cpu_start,
    }
    if conf.parallel_frontend:
        cpu = timings["frontend_cpu_s"] + timings["estimator_cpu_s"]
    else:
        cpu = timings["estimator_cpu_s"]
    timings["cpu_per_sequence_s"] = cpu / span if span > 0 else float("inf")
    # each smoother's keyframes as they left its window, in the order of est.kf_t
    smoothed = [sm.state(k) for sm, k in est.kf_refs]
    return RunResult(
        trajectory=trajectory,
        keyframes=_stack(kf_t, est.kf_states),
        smoothed=_stack(kf_t, smoothed),
        batch=batch,
        landmarks=landmarks,
        tracks_dir=tracks_dir,
        frontend=fstats,
        smoother=_merged_stats(windows),
        init_method=est.segments[0].init_method,
        lag_s=float(lag),
        timings_s=timings,
        segments=est.segments,
        trajectory_segment=trajectory_segment,
        keyframe_segment=np.asarray(est.kf_segment, dtype=int),
        frame_log=sorted(est.frame_log),
        keyframe_td=np.asarray(est.kf_td),
        keyframe_covariance=np.array(est.kf_cov) if conf.smoother.covariance else None,
        td_estimated=est.timing.estimate,
        readout_s=est.timing.readout,
        shutter_stamp=str(est.timing.shutters[0].stamp),
        td_at_bound_keyframes=sum(w.td.at_bound for w in windows if w.td is not None),
        calibration=(
            calibration
            if calibration is not None
            else windows[-1].calibration_summary()
        ),
    )
