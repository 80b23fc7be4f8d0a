"""The landmarks of one smoother window: creation, gating and projection factors.

A track becomes a landmark L(j) when it can be placed: from a stereo pair
(triangulated in cam0, depth-bounded) once a second keyframe sees it (a single
keyframe's pair constrains no pose), or, in mono, from a multi-view DLT over the
keyframes that saw it once it has `min_mono_observations` of them with enough
parallax (checked in front of and consistent with every view). A landmark gets a weak
prior (iSAM2 needs it determinate) and one projection factor per observation; a new
observation of a known landmark is gated on its reprojection error from the
predicted pose. Landmarks leave with the window: `refresh` forgets those the
fixed-lag smoother marginalized, and mono buffers of tracks that ended before the
window are dropped, so memory stays flat with sequence length.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L

from frontend.config_ranges import ANGLE, between, pos, ranged
from frontend.geometry import StereoRig, triangulate
from frontend.types import CameraCalibration

from . import factors
from .factors import RobustLoss
from .observations import KeyframeObservations
from .projections import CameraProjections, WrittenCameras
from .window import Contributor, GraphDelta, KeyframeContext, WindowView


@dataclass(frozen=True, kw_only=True)
class VisionConfig:
    pixel_sigma_px: float = ranged(1.0, pos(1e3))
    """Measurement noise of an undistorted feature, pixels."""
    robust_loss: RobustLoss = RobustLoss.HUBER
    """Robust loss on reprojection errors."""
    robust_k: float = ranged(1.345, pos())
    """Robust loss parameter, in units of the pixel sigma."""
    max_reprojection_error_px: float = ranged(5.0, pos())
    """Observations of known landmarks further off than this are not added, pixels."""
    landmark_prior_sigma_m: float = ranged(10.0, pos())
    """Weak prior on each landmark (keeps iSAM2 determinate), metres."""
    min_depth_m: float = ranged(0.2, pos())
    """Landmarks triangulated closer are rejected, metres."""
    max_depth_m: float = ranged(30.0, pos(), at_least="min_depth_m")
    """Landmarks triangulated from the stereo pair farther are rejected, metres (the
    baseline bounds their error)."""
    max_depth_motion_m: float = ranged(1000.0, pos(), at_least="min_depth_m")
    """Landmarks triangulated along the motion farther are rejected, metres. Their
    error is bounded by `min_parallax_deg`, not by a depth: a far scene (a drone over
    a coast at 40-300 m) needs them, and with the stereo limit (30 m) it lost track
    every ~3 s (scripts/bench_far_scenes.py)."""
    min_parallax_deg: float = ranged(2.0, ANGLE)
    """Mono landmarks need this much angle between their first and last rays,
    degrees."""
    min_mono_observations: int = ranged(3, between(2, 10_000))
    """Keyframes a mono track needs before it becomes a landmark."""
    use_stereo: bool = True
    """Use cam1 observations (triangulation and factors) when present."""
    stereo_min_keyframes: int = ranged(2, between(1, 2))
    """A stereo track becomes a landmark at its second keyframe (1: at its first).
    One keyframe's stereo pair says nothing about the pose (the rig is rigid) but
    costs the smoother a landmark; on fast hand-held motion most tracks end before
    the next keyframe. The point is triangulated from the first pair at that
    keyframe's current estimate and gated in the new view."""
    max_right_views: int = ranged(0, between(0, 1_000_000))
    """A stereo landmark's cam1 factors stop after this many (0: one at every
    keyframe with a stereo match). Each cam1 factor costs the smoother as much as a
    cam0 one, but they pay: on the five euroc bench sequences 1 made the ATE 1.32x
    worse and 2 1.20x (scripts/bench_vio.py --against,
    docs/log/2026-12-24-speed-sessions-7-21.md)."""
    max_new_landmarks: int = ranged(60, between(0, 1_000_000))
    """At most this many landmarks are created per keyframe, mono or stereo (bounds
    the update cost: on fast hand-held motion, where tracks live a few frames, 1000
    made the smoother 1.8x slower for 4 % less ATE; on slower motion fewer are new
    anyway; docs/log/2026-12-24-speed-sessions-7-21.md)."""
    marginalize_ended: bool = True
    """A landmark whose track has ended (its keyframe brought no observation of
    it) leaves the window with the oldest keyframe that saw it, not with the newest:
    its factors enter the marginal prior as ties among those keyframes' poses, and
    the prior holds only landmarks still tracked. Nothing can observe it again, so
    only relinearization is lost; an update's cost is mostly the prior's landmarks
    (scripts/bench_backend.py, docs/log/2026-12-24-speed-sessions-7-21.md)."""


@dataclass
class VisionCounts:
    """What one keyframe's observations did (the health monitor reads these)."""

    known: int = 0  # observations of landmarks already in the window
    rejected: int = 0  # ... of which the reprojection gate refused
    factors: int = 0  # projection factors added


class Landmarks(Contributor):
    """Landmarks and their factors for one window (see the module docstring); the
    window's keyframe poses and times come from the `WindowView` of each keyframe."""

    def __init__(
        self,
        conf: VisionConfig,
        cameras: tuple[CameraCalibration, ...],
        projections: CameraProjections | None = None,
    ):
        """projections: where the projection factors act (default: on X(k) through
        the written calibration; `calibration.Refinement` when it is refined)."""
        self.conf, self.cams = conf, cameras
        self.projections = projections or WrittenCameras(cameras)
        # (4, 4) body_from_cam of each camera for gating and triangulation, as of
        # the start of each keyframe (the written or the latest refined ones)
        self.body_from_cam_matrix = self.projections.body_from_cams()
        self.window: WindowView | None = None  # of the keyframe being added
        self.rig = (
            StereoRig.from_calibrations(cameras[0], cameras[1])
            if len(cameras) > 1 and conf.use_stereo
            else None
        )
        self.noise = factors.pixel_noise(
            conf.pixel_sigma_px, conf.robust_loss, conf.robust_k
        )
        self.active: dict[int, int] = {}  # track id -> landmark index, in the window
        self.points: dict[int, np.ndarray] = {}  # landmark index -> latest estimate
        self.right_views: dict[int, int] = {}  # landmark index -> its cam1 factors
        self.mono: dict[int, list[tuple[int, np.ndarray]]] = {}  # track -> (kf, xy)
        # track -> its first stereo keyframe (kf, xy, xy_right), not yet a landmark
        self.stereo_first: dict[int, tuple[int, np.ndarray, np.ndarray]] = {}
        self.next_index = 0
        self.first_keyframe: dict[int, int] = {}  # landmark index -> first view's kf
        self.ended: set[int] = set()  # landmarks whose track ended, still in window
        self._views: dict[int, np.ndarray] = {}  # keyframe -> cam0_from_world
        self.num_created = 0
        self.num_factors = 0
        self.counts = VisionCounts()  # of the last keyframe

    # --- the window's hooks (window.Contributor) -----------------------------------

    def keyframe(self, kf: KeyframeContext, delta: GraphDelta) -> None:
        if kf.obs is None:  # a window reset: no observations
            return
        self.counts = self.observe(
            kf.k,
            kf.t,
            kf.world_from_body,
            kf.obs,
            kf.oldest_t,
            kf.gate_px,
            delta.graph,
            delta.values,
            delta.stamps,
            kf.window,
        )

    def restarted(self) -> None:
        self.clear()

    def read(self, est: gtsam.Values, k: int) -> None:
        self.refresh(est)

    def batch_initial(self, initial: gtsam.Values, window: WindowView) -> None:
        for j, point in self.points.items():
            if initial.exists(L(j)):
                initial.update(L(j), point)

    def pose_of(self, k: int) -> np.ndarray:
        assert self.window is not None
        return self.window.image_pose(k)

    def time_of(self, k: int) -> float:
        assert self.window is not None
        return self.window.time(k)

    def clear(self) -> None:
        """Forget the window's landmarks (the smoother restarted); points stay."""
        self.active.clear()
        self.mono.clear()
        self.stereo_first.clear()
        self.right_views.clear()
        self.first_keyframe.clear()
        self.ended.clear()

    # --- geometry ------------------------------------------------------------------

    def cam_from_world(self, T: np.ndarray, cam: int) -> np.ndarray:
        return np.linalg.inv(T @ self.body_from_cam_matrix[cam])

    def _view(self, k: int) -> np.ndarray:
        """cam0_from_world of keyframe k, computed once per `observe` (the poses
        do not change during it)."""
        view = self._views.get(k)
        if view is None:
            view = self._views[k] = self.cam_from_world(self.pose_of(k), 0)
        return view

    def reprojection_px(
        self, cam_from_world: np.ndarray, point: np.ndarray, cam: int, xy: np.ndarray
    ) -> float:
        """Reprojection error of `point` seen at normalized `xy` by a camera."""
        pc = cam_from_world[:3, :3] @ point + cam_from_world[:3, 3]
        if pc[2] <= 1e-3:
            return np.inf
        return float(np.linalg.norm(pc[:2] / pc[2] - xy) * self.cams[cam].model.K[0, 0])

    def reprojection_many_px(
        self, cam_from_world: np.ndarray, points: np.ndarray, cam: int, xy: np.ndarray
    ) -> np.ndarray:
        """`reprojection_px` of points (N, 3) seen at xy (N, 2) by one camera, (N,)
        (NaN where xy is)."""
        pc = points @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            err = np.linalg.norm(pc[:, :2] / z[:, None] - xy, axis=1)
        err *= self.cams[cam].model.K[0, 0]
        err[z <= 1e-3] = np.inf
        return err

    def stereo_point(
        self, T: np.ndarray, xy: np.ndarray, xy_right: np.ndarray
    ) -> np.ndarray | None:
        """World point of a stereo observation from body pose T (None: bad depth)."""
        assert self.rig is not None
        p = triangulate(self.rig, xy[None], xy_right[None])[0]
        if not (self.conf.min_depth_m < p[2] < self.conf.max_depth_m):
            return None
        world_from_cam = T @ self.body_from_cam_matrix[0]
        return world_from_cam[:3, :3] @ p + world_from_cam[:3, 3]

    def mono_point(self, buffer: list[tuple[int, np.ndarray]]) -> np.ndarray | None:
        """Multi-view DLT from buffered keyframe observations and current pose
        estimates (None: too little parallax, or inconsistent with a view)."""
        rows, rays = [], []
        views = [self._view(k) for k, _ in buffer]
        for cam_from_world, (_, xy) in zip(views, buffer, strict=True):
            P = cam_from_world[:3, :]
            rows += [xy[0] * P[2] - P[0], xy[1] * P[2] - P[1]]
            rays.append(cam_from_world[:3, :3].T @ np.array([xy[0], xy[1], 1.0]))
        a, b = rays[0] / np.linalg.norm(rays[0]), rays[-1] / np.linalg.norm(rays[-1])
        if np.degrees(np.arccos(np.clip(a @ b, -1, 1))) < self.conf.min_parallax_deg:
            return None
        _, _, vt = np.linalg.svd(np.asarray(rows))
        X_h = vt[-1]
        if abs(X_h[3]) < 1e-12:
            return None
        point = X_h[:3] / X_h[3]
        gate = self.conf.max_reprojection_error_px
        for cam_from_world, (_, xy) in zip(views, buffer, strict=True):
            # in front of and consistent with every view
            if self.reprojection_px(cam_from_world, point, 0, xy) > gate:
                return None
            depth = (cam_from_world[:3, :3] @ point + cam_from_world[:3, 3])[2]
            if not (self.conf.min_depth_m < depth < self.conf.max_depth_motion_m):
                return None
        return point

    # --- factors -------------------------------------------------------------------

    def _projection(
        self,
        graph,
        k: int,
        j: int,
        cam: int,
        xy: np.ndarray,
        counts: VisionCounts,
        pixel: np.ndarray | None = None,
    ) -> None:
        """Keyframe k's projection factor of landmark j in camera `cam`, seen at
        normalized xy (`pixel`: the same as an undistorted pixel, if known)."""
        if pixel is None:
            pixel = factors.to_pixels(self.cams[cam], xy)
        if cam == 1:
            self.right_views[j] = self.right_views.get(j, 0) + 1
        self.first_keyframe[j] = min(k, self.first_keyframe.get(j, k))
        graph.add(self.projections.projection(k, j, cam, pixel, self.noise))
        self.num_factors += 1
        counts.factors += 1

    def _wants_right(self, j: int) -> bool:
        limit = self.conf.max_right_views
        return limit <= 0 or self.right_views.get(j, 0) < limit

    def _create(self, graph, values, point: np.ndarray) -> int:
        j = self.next_index
        self.next_index += 1
        values.insert(L(j), point)
        graph.add(factors.landmark_prior(j, point, self.conf.landmark_prior_sigma_m))
        self.points[j] = point
        self.num_created += 1
        return j

    def _create_from_pair(
        self,
        k: int,
        first: tuple[int, np.ndarray, np.ndarray],
        xy: np.ndarray,
        xy_right: np.ndarray | None,
        views: list[np.ndarray],
        gate_px: float,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        counts: VisionCounts,
    ) -> int | None:
        """The landmark of a track first seen in stereo at keyframe `first[0]` and now
        at k (None: bad depth, or the new view disagrees). The new view is the first
        look at an existing point: it counts as a known observation."""
        kk, xy0, xr0 = first
        point = self.stereo_point(self.pose_of(kk), xy0, xr0)
        if point is None:
            return None
        counts.known += 1
        if self.reprojection_px(views[0], point, 0, xy) > gate_px:
            counts.rejected += 1
            return None
        j = self._create(graph, values, point)
        self._projection(graph, kk, j, 0, xy0, counts)
        self._projection(graph, kk, j, 1, xr0, counts)
        self._projection(graph, k, j, 0, xy, counts)
        if (
            xy_right is not None
            and self._wants_right(j)
            and self.reprojection_px(views[1], point, 1, xy_right) < gate_px
        ):
            self._projection(graph, k, j, 1, xy_right, counts)
        return j

    def observe(
        self,
        k: int,
        t: float,
        T_pred: np.ndarray,
        obs: KeyframeObservations,
        oldest_t: float,
        gate_px: float,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        stamps: dict[int, float],
        window: WindowView,
    ) -> VisionCounts:
        """Add keyframe k's observations (predicted pose T_pred): factors for known
        landmarks that pass the gate, new landmarks where they can be placed.
        Keyframes before `oldest_t` may leave the window with this update."""
        counts = VisionCounts()
        self._views = {}
        self.window = window
        self.body_from_cam_matrix = self.projections.body_from_cams()
        stale = [
            tid for tid, b in self.mono.items() if self.time_of(b[-1][0]) < oldest_t
        ]
        for tid in stale:  # tracks that ended before the window: forget
            del self.mono[tid]
        for tid in [
            tid for tid, f in self.stereo_first.items() if self.time_of(f[0]) < oldest_t
        ]:
            del self.stereo_first[tid]
        delayed = self.rig is not None and self.conf.stereo_min_keyframes > 1
        new_count = 0
        views = [self.cam_from_world(T_pred, c) for c in range(len(self.cams))]
        has_right = np.all(np.isfinite(obs.xy_right), axis=1).tolist()
        # the gate of the observations of landmarks in the window, in one go
        ids = obs.ids.tolist()
        known = [i for i, tid in enumerate(ids) if tid in self.active]
        err0, err1 = np.full(len(ids), np.inf), np.full(len(ids), np.inf)
        if known:
            points = np.array([self.points[self.active[ids[i]]] for i in known])
            err0[known] = self.reprojection_many_px(views[0], points, 0, obs.xy[known])
            if self.rig is not None:
                err1[known] = self.reprojection_many_px(
                    views[1], points, 1, obs.xy_right[known]
                )
        pixels = factors.to_pixels(self.cams[0], obs.xy)
        pixels_right = (
            factors.to_pixels(self.cams[1], obs.xy_right)
            if self.rig is not None
            else None
        )
        for i, (tid, xy, xr, right) in enumerate(
            zip(ids, obs.xy, obs.xy_right, has_right, strict=True)
        ):
            j = self.active.get(tid)
            stereo = self.rig is not None and right
            if j is not None:
                counts.known += 1
                if err0[i] > gate_px:
                    counts.rejected += 1
                    continue
                self._projection(graph, k, j, 0, xy, counts, pixels[i])
                if stereo and err1[i] < gate_px and self._wants_right(j):
                    assert pixels_right is not None
                    self._projection(graph, k, j, 1, xr, counts, pixels_right[i])
                stamps[L(j)] = t
                continue
            if new_count >= self.conf.max_new_landmarks:
                continue
            first = self.stereo_first.pop(tid, None) if delayed else None
            if first is not None:
                j = self._create_from_pair(
                    k,
                    first,
                    xy,
                    xr if stereo else None,
                    views,
                    gate_px,
                    graph,
                    values,
                    counts,
                )
                if j is not None:
                    new_count += 1
                    self.active[tid], stamps[L(j)] = j, t
                    continue
            if stereo and delayed:
                self.stereo_first[tid] = (k, xy, xr)  # (again) the first pair
                continue
            if stereo:
                new_count += 1
                point = self.stereo_point(T_pred, xy, xr)
                if point is not None:
                    j = self._create(graph, values, point)
                    self._projection(graph, k, j, 0, xy, counts)
                    self._projection(graph, k, j, 1, xr, counts)
                    self.active[tid], stamps[L(j)] = j, t
                continue
            buf = [
                (kk, v)
                for kk, v in self.mono.get(tid, [])
                if self.time_of(kk) >= oldest_t
            ] + [(k, xy)]
            self.mono[tid] = buf
            if len(buf) < self.conf.min_mono_observations:
                continue
            point = self.mono_point(buf)
            if point is None:
                continue
            new_count += 1
            j = self._create(graph, values, point)
            for kk, v in buf:
                self._projection(graph, kk, j, 0, v, counts)
            self.active[tid], stamps[L(j)] = j, t
            del self.mono[tid]
        if self.conf.marginalize_ended:
            self._retire_ended(set(ids), stamps)
        return counts

    def _retire_ended(self, seen: set[int], stamps: dict[int, float]) -> None:
        """Landmarks of tracks missing from this keyframe leave the window with the
        oldest keyframe that saw them (track ids are never reused)."""
        for tid, j in self.active.items():
            if tid not in seen and j not in self.ended:
                self.ended.add(j)
                stamps[L(j)] = self.time_of(self.first_keyframe[j])

    def refresh(self, est: gtsam.Values) -> None:
        """Take the smoother's estimates; forget landmarks it marginalized."""
        for tid, j in list(self.active.items()):
            if est.exists(L(j)):
                self.points[j] = est.atPoint3(L(j))
            else:
                del self.active[tid]
                self.right_views.pop(j, None)
                self.first_keyframe.pop(j, None)
                self.ended.discard(j)

    def take_batch(self, result: gtsam.Values) -> None:
        """Points from a batch solution (every landmark ever created)."""
        for j in list(self.points):
            if result.exists(L(j)):
                self.points[j] = result.atPoint3(L(j))
