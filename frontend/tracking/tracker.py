"""The visual frontend: images -> feature tracks (mono or stereo), with statistics.

Per frame: the image mapped to the stream's reference exposure (a gain and offset
fitted to the tracks, `exposure.py`), KLT from the previous frame (initialized by the
gyro rotation), then a refinement against each track's anchor image (the frame it was
born in) that stops frame-to-frame drift, a forward-backward check, an essential
matrix test (USAC, gyro-checked), replenishment on a grid, stereo matching. While
the motion is slow, every other frame is skipped (`SkipConfig`).
"""

from __future__ import annotations

import logging
import time
from collections import Counter, defaultdict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from ..camera import project, undistort_points
from ..config_ranges import UNIT, between, nonneg, pos, ranged
from ..contracts import FrameResult, FrontendStats
from ..errors import InputError
from ..geometry import log_so3
from ..types import CameraCalibration, FrameStatus, Sequence, Tracks
from .detect import DetectorConfig, detect
from .exposure import (
    Exposure,
    ExposureConfig,
    ExposureTracker,
    blurred_levels,
    sample,
)
from .gyro import GyroIntegrator, camera_rotation
from .keyframes import KeyframeConfig, is_keyframe, rotation_compensated_parallax
from .klt import KltConfig, track
from .outliers import OutlierConfig, reject_outliers
from .photometric import normalize
from .refine import AnchorImages, compose_affines, refine
from .stereo import StereoConfig, StereoRig, match
from .track_table import TrackTableBuilder

logger = logging.getLogger(__name__)


_FLOW_STEPS_MAX = 3.0
"""The flow prediction extrapolates a track's last step over at most this many of
its lengths (`FrontendConfig.use_flow_prediction`)."""


@dataclass(frozen=True, kw_only=True)
class SkipConfig:
    """Frames left untracked while the motion is slow (a 30 Hz camera's every frame
    is not needed then: only keyframes, 3-5 a second, reach the smoother). After a
    tracked frame the next one is skipped when it would not be a keyframe (by the
    time since the last one, or by the parallax and track loss since it,
    extrapolated) and tracking straight on to the frame after it stays easy: the
    flow the prediction missed (the last tracked step's KLT residual, per second)
    would stay below `max_flow_px` over the longer step, and the gyro turns by less
    than `max_rotation_deg` over it. On fast hand-held motion (median residual 5-9
    px a frame, 2.4-3.7 deg) nothing is skipped; a fixed half rate there broke
    tracking (phone_room4, TUM-VI room4 motion: ATE 6.35 -> 57.9 cm in 5 segments;
    docs/log/2026-12-24-speed-sessions-7-21.md)."""

    max_in_row: int = ranged(1, between(0, 100))
    """Frames skipped in a row at most (0: track every frame)."""
    max_flow_px: float = ranged(5.0, nonneg())
    """Unpredicted image motion allowed over the step from the last tracked frame,
    pixels (KLT's residual after the prediction; with the gyro's alone 1.4-1.8 px a
    frame median on the presets)."""
    max_rotation_deg: float = ranged(3.0, nonneg(180))
    """Camera rotation allowed over that step, degrees (from the gyro; without a
    gyro nothing is skipped)."""


@dataclass(frozen=True, kw_only=True)
class FrontendConfig:
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    klt: KltConfig = field(default_factory=KltConfig)
    outliers: OutlierConfig = field(default_factory=OutlierConfig)
    stereo: StereoConfig = field(default_factory=StereoConfig)
    keyframes: KeyframeConfig = field(default_factory=KeyframeConfig)
    skip: SkipConfig = field(default_factory=SkipConfig)
    """Frames left untracked while the motion is slow (status `skipped`; the
    estimator gives them the IMU's prediction like any frame between keyframes)."""
    exposure: ExposureConfig = field(default_factory=ExposureConfig)
    """Exposure compensation (`tracking/exposure.py`): images mapped to one
    reference exposure before tracking, from a gain and offset fitted to the tracks."""
    use_imu_prediction: bool = True
    """Predict feature positions from the gyro rotation between frames."""
    use_flow_prediction: bool = False
    """Add to each track's predicted position the image motion the rotation did not
    explain at its last step (the translation's flow), scaled to this step's length
    (constant velocity; not across a gap of more than 3 steps). KLT then starts
    7-11x closer to where it finds the tracks (median 0.3-0.6 px against 2.4-5.3 px
    with the rotation alone, on seven sequences), so more frames pass `skip`'s flow
    limit: the frontend is 7-13 % faster, the tracks as close to the renderer's
    truth. Off by default: over 30 bench_vio sequences its ATE is 1.019x (90 %
    interval 0.985-1.055) with 7 beyond +10 % (a no-op control: 2 of 20), which the
    issue's per-seed accuracy rule does not allow (scripts/bench_vio.py --against;
    docs/log/2026-12-24-speed-sessions-7-21.md)."""
    use_anchor_refinement: bool = True
    """Re-track each feature from its anchor image to stop frame-to-frame drift."""
    refine_every: int = ranged(2, between(0, 1_000_000))
    """Run the anchor refinement every this many tracked frames, and at every keyframe
    whatever the count (0: at keyframes only). Frame-to-frame drift between
    refinements is small and only keyframes reach the smoother. Every 2nd rather than
    every frame: the frontend 5-9 % faster alone, the real-time factor 1.072x paired
    (90 % interval 1.047-1.099, six sequences), the tracks at keyframes as close to
    the renderer's truth. The ATE over 30 bench_vio sequences is 0.989x (0.966-1.012)
    with one beyond +10 % (+13 %), where a round-off control reads 0.998x with two
    beyond (+19 %); over seven phone sequences 1.079x against the control's 1.086x
    (scripts/bench_speed.py, bench_vio.py --against, bench_phone.py;
    docs/log/2026-12-24-speed-sessions-7-21.md)."""
    backward_check: bool = True
    """Track each point back to the previous frame and drop it unless it returns
    within `klt.max_fb_error_px` (the anchor refinement is a second, independent
    check: it drops tracks that disagree with their birth patch)."""
    refine_window_px: int = ranged(11, between(3, 11))
    """KLT window of the anchor refinement, pixels (small: keeps off occlusion
    edges; at most 11, what the refinement mosaic's 15 px cells hold)."""
    max_anchor_disagreement_px: float = ranged(1.0, pos())
    """Drop a track whose anchor refinement moves it more than this, pixels."""
    keyframe_threshold_px: float = ranged(0.5, nonneg())
    """Epipolar threshold of the keyframe checks, pixels (tracks are refined, so
    tight)."""
    num_check_keyframes: int = ranged(3, between(0, 100))
    """At a keyframe, tracks are checked against this many recent keyframes'
    positions."""
    blank_max_std: float = ranged(2.0, nonneg(255))
    """An image whose intensity std is below this is blank (grey levels)."""
    saturated_fraction: float = ranged(0.8, UNIT)
    """An image with more than this fraction of pixels at 255 is saturated."""
    max_stereo_dt_s: float = ranged(0.002, nonneg(1))
    """Left and right images further apart in time than this are not paired, seconds."""
    photometric_sigma_px: float = ranged(0.0, nonneg(1000))
    """Track on locally standardized images (`tracking/photometric.py`): invariant
    to gain and offset changes that vary across the image too (the exposure
    compensation handles one gain and offset per image), at a cost in accuracy on
    steady exposure. Gaussian neighbourhood sigma, pixels (0 = off)."""
    stereo_clahe_clip_limit: float = ranged(0.0, nonneg(1e3))
    """Contrast-limited histogram equalization of both images for stereo matching only
    (0 = off, then the right image's gain and offset are matched to the left's). CLAHE
    finds more matches on real images with very different exposures, but its local,
    image-dependent mapping biases disparities (2x the depth error on the simulator),
    and it is never used over time, where it makes KLT drift."""


def image_status(conf: FrontendConfig, image: np.ndarray) -> FrameStatus:
    # statistics of a 1/16 subsample are plenty; OpenCV's are 4x numpy's speed
    sample = np.ascontiguousarray(image[::4, ::4])
    if np.count_nonzero(sample >= 255) > conf.saturated_fraction * sample.size:
        return FrameStatus.SATURATED
    if float(cv2.meanStdDev(sample)[1][0, 0]) < conf.blank_max_std:
        return FrameStatus.BLANK
    return FrameStatus.OK


@dataclass
class _Live:
    """Tracks alive in the current frame (all arrays indexed alike)."""

    uv: np.ndarray  # (N, 2) pixels
    xy: np.ndarray  # (N, 2) normalized
    ids: np.ndarray  # (N,) int64
    anchor: np.ndarray  # (N,) int64 frame index of each track's anchor image
    anchor_uv: np.ndarray  # (N, 2) position in the anchor image
    level: (
        np.ndarray
    )  # (N,) blurred intensity at birth, grey levels, reference exposure
    affine: np.ndarray  # (N, 2, 2) anchor -> current local affine, composed per frame
    # (the anchor refinement's patch warp)
    flow: np.ndarray  # (N, 2) px/s: the image motion the rotation did not predict,
    # over the track's last step (born tracks: the other tracks' median)

    @classmethod
    def empty(cls) -> _Live:
        e1, e2 = np.empty(0), np.empty((0, 2))
        return cls(
            e2, e2, np.empty(0, np.int64), np.empty(0, np.int64), e2, e1,
            np.empty((0, 2, 2)), e2,
        )  # fmt: skip

    def keep(self, mask: np.ndarray) -> _Live:
        return _Live(
            self.uv[mask],
            self.xy[mask],
            self.ids[mask],
            self.anchor[mask],
            self.anchor_uv[mask],
            self.level[mask],
            self.affine[mask],
            self.flow[mask],
        )

    def with_positions(self, uv: np.ndarray, xy: np.ndarray) -> _Live:
        return replace(self, uv=uv, xy=xy)

    def __len__(self) -> int:
        return len(self.ids)


class _Frontend:
    """State carried from frame to frame (one instance per run)."""

    def __init__(self, conf: FrontendConfig, seq: Sequence):
        self.conf, self.seq = conf, seq
        self.cal: CameraCalibration = seq.cameras[0]
        self.model = self.cal.model
        self.focal = float(self.model.K[0, 0])
        self.size = (self.model.width, self.model.height)
        limit = conf.stereo_clahe_clip_limit
        self.clahe = cv2.createCLAHE(limit, (8, 8)) if limit > 0 else None
        self.live = _Live.empty()
        self.images = AnchorImages()  # anchor frames' and the last prepared images
        self.prev: tuple[int, float] | None = None  # (frame, t)
        self.kf: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, ids, xy)
        self.kfs: list[tuple[float, np.ndarray, np.ndarray]] = []  # recent keyframes
        self.next_id = 0
        self.since_refined = 0  # tracked frames since the last anchor refinement
        self.flow_rate: float | None = None  # last step's KLT residual, px/s
        self.last_dt: float | None = None  # the last tracked step's length, s
        # (t, parallax px, tracked fraction) since the keyframe, at the last frame
        self.since_kf: tuple[float, float, float] | None = None
        self.exposure = ExposureTracker(conf.exposure)
        self.gyro = (
            GyroIntegrator(seq.imu)
            if conf.use_imu_prediction and len(seq.imu) >= 2
            else None
        )
        self.ess: Counter[str] = Counter()
        self.dropped: Counter[str] = Counter()
        self.prewarped = 0  # frames tracked from a gyro-warped previous image
        self.residual_px: list[float] = []  # per tracked step: KLT's median distance
        # from the predicted positions
        self.timing: dict[str, float] = defaultdict(float)
        self._t = 0.0

    def tick(self, name: str) -> None:
        now = time.perf_counter()
        self.timing[name] += now - self._t
        self._t = now

    def stereo_pair(
        self, left: np.ndarray, right: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Both images photometrically matched for stereo KLT."""
        if self.clahe is not None:
            return self.clahe.apply(left), self.clahe.apply(right)
        ls, rs = left[::4, ::4], right[::4, ::4]
        gain = float(ls.std()) / max(float(rs.std()), 1e-6)
        offset = float(ls.mean()) - gain * float(rs.mean())
        return left, cv2.addWeighted(right, gain, right, 0.0, offset)  # saturating

    def reset(self) -> None:
        self.images.retain(set())
        self.flow_rate, self.since_kf, self.last_dt = None, None, None
        self.live, self.prev, self.kf, self.kfs = (
            _Live.empty(),
            None,
            None,
            [],
        )

    def gyro_rotation(self, t0: float, t1: float) -> np.ndarray | None:
        """cam_t0_from_cam_t1 from the gyro, or None without prediction."""
        if self.gyro is None:
            return None
        return camera_rotation(self.gyro.rotation(t0, t1), self.cal.body_from_cam)

    def can_skip_to(self, t_skip: float, t_next: float) -> bool:
        """Whether the frame at t_skip can go untracked: it would not be a keyframe
        (by time or by the parallax's growth so far), and tracking from the last
        tracked frame straight to the frame at t_next stays within `skip`'s
        limits."""
        s = self.conf.skip
        if self.prev is None or self.flow_rate is None or not len(self.live):
            return False
        if self.kf is not None and self._keyframe_due(t_skip):
            return False
        dt = t_next - self.prev[1]
        if self.flow_rate * dt > s.max_flow_px:
            return False
        R = self.gyro_rotation(self.prev[1], t_next)
        return R is not None and np.degrees(np.linalg.norm(log_so3(R))) < (
            s.max_rotation_deg
        )

    def step(self, i: int, t: float, raw: np.ndarray) -> tuple[_Live, bool, np.ndarray]:
        """Process one good frame; returns the live tracks, whether it is a keyframe
        and the image tracked (at the reference exposure)."""
        self._t = time.perf_counter()
        live = self.live
        levels = blurred_levels(raw) if self.conf.exposure.enabled else None
        refined = False
        if self.prev is not None and len(live):
            every = self.conf.refine_every
            refined = self.conf.use_anchor_refinement and (
                every > 0 and self.since_refined + 1 >= every
            )
            live, image = self._track(i, t, raw, levels, refined)
            self.since_refined = 0 if refined else self.since_refined + 1
        else:
            image = self.exposure.exposure.stabilize(raw)
        d = self.conf.detector
        if len(live) < d.replenish_ratio * d.max_features:
            live = self._replenish(i, image, live, levels)
            self.tick("detect")
        keyframe = self._keyframe(t, live)
        if keyframe and self.conf.use_anchor_refinement and not refined:
            old = np.flatnonzero(live.anchor != i)  # born now: on their anchor
            kept, moved = self._refine(image, live.keep(old))
            uv, xy = live.uv.copy(), live.xy.copy()
            uv[old[kept]], xy[old[kept]] = moved.uv, moved.xy
            keep = np.ones(len(live), bool)
            keep[old[~kept]] = False
            live = live.with_positions(uv, xy).keep(keep)
            self.since_refined = 0
            self.tick("anchor")
        if keyframe:
            live = self._check_against_keyframes(t, live)
            self.kf = (t, live.ids.copy(), live.xy.copy())
            self.kfs = (self.kfs + [self.kf])[-self.conf.num_check_keyframes :]
        self.images[i] = image
        anchors = set(live.anchor.tolist()) | {i}
        self.images.retain(anchors)
        self.live, self.prev = live, (i, t)
        self.tick("keyframe")
        return live, keyframe, image

    def _exposure(
        self, levels: np.ndarray | None, live: _Live, uv: np.ndarray, predicted: bool
    ) -> Exposure:
        """The exposure to map this frame with, refitted from the tracks at `uv`
        (`predicted`: the gyro's guesses, used for this frame's KLT only)."""
        if levels is None:
            return self.exposure.exposure
        if predicted:
            exposure = self.exposure.predict(levels, live.level, uv)
        else:
            self.exposure.update(levels, live.level, uv)
            exposure = self.exposure.exposure
        self.tick("exposure")
        return exposure

    def _track(
        self,
        i: int,
        t: float,
        raw: np.ndarray,
        levels: np.ndarray | None,
        refine: bool,
    ) -> tuple[_Live, np.ndarray]:
        live, (j, t_prev) = self.live, self.prev  # type: ignore[misc]
        dt = t - t_prev
        R = self.gyro_rotation(t_prev, t)
        rotated = live.uv  # where the rotation alone puts each track
        if R is not None:
            rays = np.hstack([live.xy, np.ones((len(live), 1))]) @ R  # rows: R^T x
            rotated = live.uv.copy()
            front = rays[:, 2] > 0.1
            rotated[front] = project(self.model, rays[front])
        guess = None if R is None else rotated
        # constant velocity over short steps only: not across a gap in the images
        short = self.last_dt is not None and 0 < dt <= _FLOW_STEPS_MAX * self.last_dt
        if self.conf.use_flow_prediction and short and live.flow.any():
            guess = rotated + live.flow * dt
        prewarp = self._prewarp(R, live.uv, rotated)
        self.tick("klt")
        # the exposure first from where the gyro puts the tracks (a sudden step must
        # not break KLT), then again from where KLT found them
        used = self._exposure(
            levels, live, live.uv if guess is None else guess, predicted=True
        )
        image = used.stabilize(raw)
        uv, ok = track(
            self.conf.klt,
            self.images[j],
            image,
            live.uv,
            guess,
            self.size,
            check_backward=self.conf.backward_check,
            prewarp=prewarp,
        )
        self.prewarped += prewarp is not None
        self.dropped["klt"] += int((~ok).sum())
        moved = uv[ok] - (live.uv if guess is None else guess)[ok]
        if ok.any():
            self.residual_px.append(float(np.median(np.linalg.norm(moved, axis=1))))
        self.flow_rate = self.residual_px[-1] / dt if ok.any() and dt > 0 else None
        self.tick("klt")
        tracked = np.flatnonzero(ok)  # rows of the tracks still alive, before KLT
        xy_prev = live.xy[ok]
        uv_prev = live.uv[ok]
        live = live.keep(ok).with_positions(uv[ok], live.xy[ok])
        live = replace(live, affine=compose_affines(live.affine, uv_prev, live.uv))
        held = self._exposure(levels, live, live.uv, predicted=False)
        if held != used:
            image = held.stabilize(raw)
        if refine:
            kept, live = self._refine(image, live)
            xy_prev = xy_prev[kept]
            tracked = tracked[kept]
            self.tick("anchor")
        else:
            live = live.with_positions(live.uv, undistort_points(self.model, live.uv))
        if dt > 0:
            live = replace(live, flow=(live.uv - rotated[tracked]) / dt)
            self.last_dt = dt
        if not self.conf.outliers.every_frame:
            return live, image
        res = reject_outliers(
            self.conf.outliers, xy_prev, live.xy, self.focal, None if R is None else R.T
        )
        self.ess[res.status] += 1
        self.dropped["essential"] += int((~res.inliers).sum())
        self.tick("outliers")
        return live.keep(res.inliers), image

    def _prewarp(
        self, R: np.ndarray | None, uv: np.ndarray, rotated: np.ndarray
    ) -> np.ndarray | None:
        """The homography taking the previous image to this one under the gyro's
        rotation, when that turns about the optical axis by at least
        `klt.prewarp_min_deg` (else None): fitted by least squares to the tracks'
        moves from `uv` to `rotated` (where the rotation puts them), so that it
        follows the lens distortion too."""
        limit = self.conf.klt.prewarp_min_deg
        if R is None or limit <= 0 or len(uv) < 8:
            return None
        if abs(np.degrees(log_so3(R)[2])) < limit:
            return None
        H, _ = cv2.findHomography(uv.astype(np.float64), rotated.astype(np.float64), 0)
        return H

    def _refine(self, image: np.ndarray, live: _Live) -> tuple[np.ndarray, _Live]:
        """Align each track's warped birth patch with the current image (see
        refine.py); returns which tracks were kept and the kept tracks at their
        refined positions."""
        ref, ref_ok, _ = refine(
            self.conf.klt,
            self.model,
            self.images,
            image,
            live.anchor,
            live.anchor_uv,
            live.uv,
            self.conf.refine_window_px,
            live.affine,
        )
        close = (
            np.linalg.norm(ref - live.uv, axis=1) < self.conf.max_anchor_disagreement_px
        )
        w, h = self.size
        inside = (
            (ref[:, 0] >= 0)
            & (ref[:, 0] <= w - 1)
            & (ref[:, 1] >= 0)
            & (ref[:, 1] <= h - 1)
        )
        good = ref_ok & close & inside
        self.dropped["anchor"] += int((~good).sum())
        kept = live.keep(good)
        return good, kept.with_positions(
            ref[good], undistort_points(self.model, ref[good])
        )

    def _replenish(
        self, i: int, image: np.ndarray, live: _Live, levels: np.ndarray | None
    ) -> _Live:
        d = self.conf.detector
        new = detect(d, image, live.uv, d.max_features - len(live))
        if not len(new):
            return live
        ids = np.arange(self.next_id, self.next_id + len(new))
        self.next_id += len(new)
        level = (
            np.zeros(len(new))
            if levels is None
            else self.exposure.exposure.to_reference(sample(levels, new))
        )
        flow = np.median(live.flow, axis=0) if len(live) else np.zeros(2)
        return _Live(
            np.vstack([live.uv, new]),
            np.vstack([live.xy, undistort_points(self.model, new)]),
            np.concatenate([live.ids, ids]),
            np.concatenate([live.anchor, np.full(len(new), i)]),
            np.vstack([live.anchor_uv, new]),
            np.concatenate([live.level, level]),
            np.concatenate([live.affine, np.broadcast_to(np.eye(2), (len(new), 2, 2))]),
            np.vstack([live.flow, np.broadcast_to(flow, (len(new), 2))]),
        )

    def _check_against_keyframes(self, t: float, live: _Live) -> _Live:
        """Epipolar tests over the longer baselines to recent keyframes: catch slow
        slides
        (features on occlusion boundaries) that no single frame-to-frame test sees."""
        keep = np.ones(len(live), bool)
        for t_kf, ids_kf, xy_kf in self.kfs:
            _, a, b = np.intersect1d(ids_kf, live.ids, return_indices=True)
            R = self.gyro_rotation(t_kf, t)
            conf = replace(
                self.conf.outliers, threshold_px=self.conf.keyframe_threshold_px
            )
            res = reject_outliers(
                conf, xy_kf[a], live.xy[b], self.focal, None if R is None else R.T
            )
            self.ess["keyframe_" + res.status] += 1
            keep[b[~res.inliers]] = False
        self.dropped["keyframe_essential"] += int((~keep).sum())
        return live.keep(keep)

    def _keyframe(self, t: float, live: _Live) -> bool:
        if self.kf is None:
            return True
        t_kf, ids_kf, xy_kf = self.kf
        common, a, b = np.intersect1d(ids_kf, live.ids, return_indices=True)
        R = self.gyro_rotation(t_kf, t)
        parallax = rotation_compensated_parallax(
            xy_kf[a], live.xy[b], None if R is None else R.T, self.focal
        )
        fraction = len(common) / max(len(ids_kf), 1)
        self.since_kf = (t, parallax, fraction)
        return is_keyframe(self.conf.keyframes, t - t_kf, parallax, fraction)

    def keyframe_likely(self, t: float) -> bool:
        """Whether the frame at t, not yet tracked, will likely be a keyframe."""
        return self.kf is None or self._keyframe_due(t)

    def _keyframe_due(self, t: float) -> bool:
        """Whether the frame at t would likely be a keyframe: by the time since the
        last one, or by the parallax and track survival since it, extrapolated
        linearly from the last tracked frame."""
        assert self.kf is not None
        t_kf = self.kf[0]
        if self.since_kf is None or self.since_kf[0] <= t_kf:
            return is_keyframe(self.conf.keyframes, t - t_kf, 0.0, 1.0)
        t1, parallax, fraction = self.since_kf
        grow = (t - t_kf) / (t1 - t_kf)
        return is_keyframe(
            self.conf.keyframes,
            t - t_kf,
            parallax * grow,
            1.0 - (1.0 - fraction) * grow,
        )


def _pair_right(seq: Sequence, max_dt: float) -> np.ndarray:
    """Index into cam1 for each cam0 frame, -1 where no right image at that time."""
    t0 = seq.images[0].timestamps
    if len(seq.images) < 2 or len(seq.images[1]) == 0:
        return np.full(len(t0), -1)
    t1 = seq.images[1].timestamps
    j = np.clip(np.searchsorted(t1, t0), 0, len(t1) - 1)
    j_prev = np.maximum(j - 1, 0)
    near = np.where(np.abs(t1[j_prev] - t0) < np.abs(t1[j] - t0), j_prev, j)
    return np.where(np.abs(t1[near] - t0) <= max_dt, near, -1)


def _load(stream, i: int, what: str) -> np.ndarray | None:
    try:
        return stream.load(i)
    except InputError as exc:
        logger.warning("%s frame %d: %s", what, i, exc)
        return None


def run_frontend(
    conf: FrontendConfig,
    seq: Sequence,
    on_frame: Callable[[FrameResult], None] | None = None,
    tracks_file: Path | None = None,
) -> tuple[Tracks | None, FrontendStats]:
    """Track features through cam0 (and match them into cam1) of a sequence.

    `on_frame` receives each frame's result as soon as it is done (streaming consumers).
    With `tracks_file` the table is streamed to that `tracks.npz` (memory stays flat
    with sequence length) and None is returned in its place.
    """
    if not seq.images or len(seq.images[0]) == 0:
        raise InputError(f"{seq.root}: no cam0 images to track")
    left = seq.images[0]
    fe = _Frontend(conf, seq)
    use_stereo = conf.stereo.enabled and seq.is_stereo
    rig = (
        StereoRig.from_calibrations(seq.cameras[0], seq.cameras[1])
        if use_stereo
        else None
    )
    right_idx = _pair_right(seq, conf.max_stereo_dt_s)
    spill = None if tracks_file is None else Path(f"{tracks_file}.rows")
    table = TrackTableBuilder(len(left), spill)
    status = np.zeros(len(left), np.int64)
    keyframe = np.zeros(len(left), bool)
    stats = FrontendStats(num_frames=len(left))
    stereo_counts: list[int] = []
    wall, cpu = time.perf_counter(), time.process_time()
    # PNG decoding (752x480: ~1 ms stored, ~4.7 ms deflated) runs ahead on the other
    # core; a right image is read when its frame starts if it will likely be a
    # keyframe (the extrapolation that skips frames: 218 of 222 on euroc_s0, 4 read
    # in vain), so that it is decoded while the left image is tracked
    pool = ThreadPoolExecutor(max_workers=1)
    right_pool = ThreadPoolExecutor(max_workers=1) if rig is not None else None
    ahead = 4
    pending = {
        i: pool.submit(_load, left, i, "cam0") for i in range(min(ahead, len(left)))
    }
    skip, in_row = False, 0
    stamps = np.asarray(left.timestamps, float)

    def skip_next(i: int) -> bool:
        """Whether frame i + 1 goes untracked, `in_row` frames up to i skipped."""
        return (
            in_row < conf.skip.max_in_row
            and i + 2 < len(left)
            and fe.can_skip_to(float(stamps[i + 1]), float(stamps[i + 2]))
        )

    def read_right(i: int) -> np.ndarray | None:
        return _load(seq.images[1], int(right_idx[i]), "cam1")

    def untracked(i: int, t: float, st: FrameStatus) -> FrameResult:
        e2 = np.empty((0, 2))
        return FrameResult(i, t, int(st), False, np.empty(0, np.int64), e2, e2)

    for i in tqdm(
        range(len(left)), desc="track", unit="frame", disable=None, leave=False
    ):
        t = float(stamps[i])
        loading = pending.pop(i)
        if i + ahead < len(left):
            pending[i + ahead] = pool.submit(_load, left, i + ahead, "cam0")
        if skip:  # slow motion: tracked from the frame before straight to the next
            loading.cancel()
            status[i] = int(FrameStatus.SKIPPED)
            in_row += 1
            skip = skip_next(i)
            if on_frame is not None:
                on_frame(untracked(i, t, FrameStatus.SKIPPED))
            continue
        in_row = 0
        image = loading.result()
        st = FrameStatus.MISSING if image is None else image_status(conf, image)
        status[i] = int(st)
        if st is not FrameStatus.OK:
            if fe.prev is not None:
                stats.num_resets += 1
                logger.warning(
                    "frame %d (t=%.3f): %s image, tracks reset", i, t, st.name.lower()
                )
            fe.reset()
            if on_frame is not None:
                on_frame(untracked(i, t, st))
            continue
        assert image is not None
        if conf.photometric_sigma_px > 0:
            image = normalize(image, conf.photometric_sigma_px)
        right_loading = None
        if (
            right_pool is not None
            and right_idx[i] >= 0
            and (not conf.stereo.keyframes_only or fe.keyframe_likely(t))
        ):
            right_loading = right_pool.submit(read_right, i)
        live, keyframe[i], image = fe.step(i, t, image)
        xy_right = np.full((len(live), 2), np.nan)
        table.add(i, 0, live.ids, live.uv, live.xy)
        if (
            rig is not None
            and right_idx[i] >= 0
            and (keyframe[i] or not conf.stereo.keyframes_only)
        ):
            fe._t = time.perf_counter()
            right = read_right(i) if right_loading is None else right_loading.result()
            if right is not None and image_status(conf, right) is FrameStatus.OK:
                if conf.photometric_sigma_px > 0:
                    right = normalize(right, conf.photometric_sigma_px)
                m = match(
                    conf.stereo,
                    conf.klt,
                    rig,
                    *fe.stereo_pair(image, right),
                    live.uv,
                    live.xy,
                )
                table.add(i, 1, live.ids[m.ok], m.uv_right[m.ok], m.xy_right[m.ok])
                stereo_counts.append(int(m.ok.sum()))
                xy_right[m.ok] = m.xy_right[m.ok]
            fe.tick("stereo")
        elif right_loading is not None:
            right_loading.cancel()  # not needed (read in vain if it had started)
        if on_frame is not None:
            on_frame(
                FrameResult(
                    i, t, int(st), bool(keyframe[i]), live.ids, live.xy, xy_right
                )
            )
        skip = skip_next(i)  # in_row is 0 here
    pool.shutdown()
    if right_pool is not None:
        right_pool.shutdown()
    _fill_stats(
        stats, table, status, keyframe, fe, stereo_counts, time.perf_counter() - wall
    )
    stats.cpu_s = time.process_time() - cpu
    if tracks_file is not None:
        table.save(tracks_file, left.timestamps, keyframe, status)
        return None, stats
    return table.build(left.timestamps, keyframe, status), stats


def _fill_stats(
    stats: FrontendStats,
    table: TrackTableBuilder,
    status: np.ndarray,
    keyframe: np.ndarray,
    fe: _Frontend,
    stereo_counts: list[int],
    wall_s: float,
) -> None:
    names = {int(s): s.name.lower() for s in FrameStatus}
    values, counts = np.unique(status, return_counts=True)
    stats.frame_status = {
        names[int(k)]: int(v) for k, v in zip(values, counts, strict=True)
    }
    stats.num_keyframes = int(keyframe.sum())
    per_frame = table.cam0_per_frame
    ok = status == int(FrameStatus.OK)
    stats.mean_features_per_frame = float(per_frame[ok].mean()) if ok.any() else 0.0
    stats.mean_stereo_matches_per_frame = (
        float(np.mean(stereo_counts)) if stereo_counts else 0.0
    )
    lengths = np.array(list(table.cam0_track_length.values()))
    stats.median_track_length = float(np.median(lengths)) if len(lengths) else 0.0
    stats.mean_track_length = float(np.mean(lengths)) if len(lengths) else 0.0
    stats.essential = dict(fe.ess)
    stats.dropped = dict(fe.dropped)
    stats.exposure_changes = fe.exposure.changes
    stats.prewarped_frames = fe.prewarped
    stats.prediction_error_px = (
        float(np.median(fe.residual_px)) if fe.residual_px else 0.0
    )
    stats.exposure_gain_range = fe.exposure.gain_range
    n = max(int(ok.sum()), 1)
    stats.timing_ms = {k: 1e3 * v / n for k, v in fe.timing.items()}
    stats.ms_per_frame = 1e3 * wall_s / max(stats.num_frames, 1)
