"""Visual-inertial fixed-lag smoother (iSAM2 based) over keyframes, with a batch mode.

States X(k), V(k) per keyframe and bias keys B(k): one per keyframe (random walk,
through CombinedImuFactor or ImuFactor + a between-factor) or one per segment shared
by its keyframes (constant within the window); IMU factors join consecutive keyframes;
explicit landmarks L(j) with projection factors from cam0 (and cam1), a weak prior
each and a robust loss. The window is `lag_s` seconds: older states and landmarks
not seen since are marginalized, so cost per keyframe stays flat.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, L, V, X

from frontend.config import StrEnum
from frontend.stereo import StereoRig, triangulate
from frontend.types import CameraCalibration, ImuSamples

from . import factors
from .factors import RobustLoss, to_pose3
from .health import KeyframeSignals
from .initialization import InitialState
from .noise_model import inflated_params
from .observations import KeyframeObservations
from .preintegration import largest_gap_s, preintegrate

__all__ = ["KeyframeObservations", "SmootherConfig", "VioSmoother"]

logger = logging.getLogger(__name__)

State = tuple[np.ndarray, np.ndarray, gtsam.imuBias.ConstantBias]
"""A keyframe's (world_from_body (4, 4), velocity (3,) m/s, bias)."""


class BiasModel(StrEnum):
    RANDOM_WALK = "random_walk"
    CONSTANT = "constant"


class ImuFactorType(StrEnum):
    COMBINED = "combined"
    IMU = "imu"


class SmootherMode(StrEnum):
    FIXED_LAG = "fixed_lag"
    BATCH = "batch"


@dataclass(frozen=True, kw_only=True)
class SmootherConfig:
    mode: SmootherMode = SmootherMode.FIXED_LAG
    """fixed_lag (causal, bounded cost) or batch (full smoothing at the end)."""
    lag_s: float | None = None
    """Window length, seconds; None: the device file's suggested_lag_s, else 3 s."""
    bias_model: BiasModel = BiasModel.RANDOM_WALK
    """random_walk: one bias per keyframe, random walk between consecutive ones;
    constant: one bias shared by every keyframe of a segment (`bias_segment_s`), so it
    is constant across the window; segments are joined by the random walk."""
    imu_factor: ImuFactorType = ImuFactorType.COMBINED
    """For random_walk: combined (CombinedImuFactor) or imu (ImuFactor + bias
    between-factor). The constant model always uses ImuFactor on the shared bias."""
    bias_segment_s: float | None = None
    """Length of a constant-bias segment, seconds; None: the window length."""
    substeps: int = 4
    """Integration steps per IMU sample interval (first-order error at low rates)."""
    relinearize_threshold: float = 0.05
    """iSAM2 relinearization threshold."""
    extra_iterations: int = 1
    """Additional iSAM2 updates per keyframe."""
    max_imu_gap_s: float = 0.25
    """Longest IMU gap bridged (by interpolation, with `gap_variance_factor`); a
    longer one ends the segment and the run re-initializes after it, seconds."""
    gap_variance_factor: float = 100.0
    """White-noise variance factor of an IMU interval bridged across a gap of more
    than two sample periods (the interpolated samples are a guess)."""
    gap_gate_factor: float = 10.0
    """The reprojection gate of the keyframe after a bridged gap, and of the next
    two, is this many times wider (their IMU predictions are poor)."""
    also_batch: bool = False
    """Fixed-lag runs also solve the batch problem, for comparison."""
    reset_rotation_sigma_rad: float = 0.01
    """After an indeterminate update the window restarts from the predicted state
    with these priors: rotation, rad..."""
    reset_position_sigma_m: float = 0.05
    """...position, m..."""
    reset_velocity_sigma_m_s: float = 0.2
    """...velocity, m/s..."""
    reset_accel_bias_sigma_m_s2: float = 0.1
    """...accelerometer bias, m/s^2..."""
    reset_gyro_bias_sigma_rad_s: float = 0.01
    """...and gyro bias, rad/s."""


@dataclass(frozen=True, kw_only=True)
class VisionConfig:
    pixel_sigma_px: float = 1.0
    """Measurement noise of an undistorted feature, pixels."""
    robust_loss: RobustLoss = RobustLoss.HUBER
    """Robust loss on reprojection errors."""
    robust_k: float = 1.345
    """Robust loss parameter, in units of the pixel sigma."""
    max_reprojection_error_px: float = 5.0
    """Observations of known landmarks further off than this are not added, pixels."""
    landmark_prior_sigma_m: float = 10.0
    """Weak prior on each landmark (keeps iSAM2 determinate), metres."""
    min_depth_m: float = 0.2
    """Landmarks triangulated closer are rejected, metres."""
    max_depth_m: float = 30.0
    """Landmarks triangulated farther are rejected, metres."""
    min_parallax_deg: float = 2.0
    """Mono landmarks need this much angle between their first and last rays,
    degrees."""
    min_mono_observations: int = 3
    """Keyframes a mono track needs before it becomes a landmark."""
    use_stereo: bool = True
    """Use cam1 observations (triangulation and factors) when present."""
    max_new_landmarks: int = 1000
    """At most this many landmarks are created per keyframe, mono or stereo (bounds
    the update cost)."""


@dataclass(frozen=True, kw_only=True)
class ZuptConfig:
    enabled: bool = True
    """Zero-velocity factors while the device rests."""
    max_flow_px: float = 0.3
    """Median feature motion between keyframes below which the camera is still,
    pixels."""
    max_gyro_std: float = 0.01
    """and the gyro std below this, rad/s."""
    sigma_velocity: float = 0.005
    """Zero-velocity factor sigma, m/s."""


@dataclass
class SmootherStats:
    num_keyframes: int = 0
    num_landmarks: int = 0
    num_vision_factors: int = 0
    recoveries: Counter = field(default_factory=Counter)
    zupt_keyframes: int = 0
    update_ms: list[float] = field(default_factory=list)


class VioSmoother:
    """Keyframe-by-keyframe estimator; feed `add_keyframe`, read `state(k)`."""

    def __init__(
        self,
        conf: SmootherConfig,
        vision: VisionConfig,
        zupt: ZuptConfig,
        lag_s: float,
        params: gtsam.PreintegrationCombinedParams,
        imu: ImuSamples,
        cameras: tuple[CameraCalibration, ...],
        init: InitialState,
    ):
        self.conf, self.vision, self.zupt, self.lag_s = conf, vision, zupt, lag_s
        self.params, self.imu, self.cams = params, imu, cameras
        self.K = [factors.calibration(c) for c in cameras]
        self.body_from_cam = [to_pose3(c.body_from_cam) for c in cameras]
        self.rig = (
            StereoRig.from_calibrations(cameras[0], cameras[1])
            if len(cameras) > 1 and vision.use_stereo
            else None
        )
        self.noise = factors.pixel_noise(
            vision.pixel_sigma_px, vision.robust_loss, vision.robust_k
        )
        self.stats = SmootherStats()
        self.times: list[float] = []
        self.estimates: dict[
            int, tuple[np.ndarray, np.ndarray, gtsam.imuBias.ConstantBias]
        ] = {}
        self.landmarks: dict[int, int] = {}  # track id -> landmark index, while active
        self.points: dict[int, np.ndarray] = {}  # landmark index -> latest estimate
        self.mono: dict[
            int, list[tuple[int, np.ndarray]]
        ] = {}  # track id -> (kf, xy) buffer
        self.next_landmark = 0
        self.bias_of: dict[int, int] = {}  # keyframe -> index of its bias key B(.)
        self.combined = (
            conf.bias_model is BiasModel.RANDOM_WALK
            and conf.imu_factor is ImuFactorType.COMBINED
        )
        self.random_walk = np.sqrt(
            np.concatenate(
                [
                    np.diag(params.getBiasAccCovariance()),
                    np.diag(params.getBiasOmegaCovariance()),
                ]
            )
        )  # (6,) accel then gyro, per sqrt(s)
        self.full_graph = gtsam.NonlinearFactorGraph()
        self.full_values = gtsam.Values()
        self.keep_full = conf.mode is SmootherMode.BATCH or conf.also_batch
        self.init = init
        self.bridged_params = inflated_params(params, conf.gap_variance_factor)
        self.signals: KeyframeSignals | None = None  # of the newest keyframe
        self._known = self._rejected = self._vision_factors = 0
        self._reset = False
        self._gate_px = vision.max_reprojection_error_px
        self._wide_gate_until = -1
        self._new_smoother()

    # --- window management ---------------------------------------------------------

    def _new_smoother(self) -> None:
        p = gtsam.ISAM2Params()
        p.setRelinearizeThreshold(self.conf.relinearize_threshold)
        p.relinearizeSkip = 1
        self.smoother = gtsam.IncrementalFixedLagSmoother(self.lag_s, p)

    def _priors(
        self,
        k: int,
        T: np.ndarray,
        v: np.ndarray,
        bias: gtsam.imuBias.ConstantBias,
        pose_cov: np.ndarray,
        v_sigma: float,
        b_sigma: np.ndarray,
    ) -> gtsam.NonlinearFactorGraph:
        g = gtsam.NonlinearFactorGraph()
        for f in factors.state_priors(k, T, v, bias, pose_cov, v_sigma, b_sigma):
            g.add(f)
        return g

    def _update(
        self,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        stamps: dict[int, float],
    ) -> bool:
        import time

        start = time.perf_counter()
        try:
            # gtsam's stub wants Mapping[SupportsInt, ...]: dict keys are invariant
            self.smoother.update(graph, values, stamps)  # type: ignore[arg-type]
            for _ in range(self.conf.extra_iterations):
                self.smoother.update()
        except RuntimeError as exc:  # GTSAM's indeterminant system and friends
            logger.warning(
                "smoother update failed at keyframe %d (%s): window reset",
                len(self.times) - 1,
                str(exc).splitlines()[0][:120],
            )
            self.stats.recoveries["indeterminate_system"] += 1
            self._reset = True
            return False
        finally:
            self.stats.update_ms.append(1e3 * (time.perf_counter() - start))
        if self.keep_full:
            self.full_graph.push_back(graph)
            self.full_values.insert(values)
        return True

    def _restart(
        self,
        k: int,
        t: float,
        T: np.ndarray,
        v: np.ndarray,
        bias: gtsam.imuBias.ConstantBias,
    ) -> None:
        """Reinitialize the window at keyframe k from the last good state."""
        self._new_smoother()
        self.landmarks.clear()
        self.mono.clear()
        c = self.conf
        cov = np.diag(
            [c.reset_rotation_sigma_rad**2] * 3 + [c.reset_position_sigma_m**2] * 3
        )
        b_sigma = np.array(
            [c.reset_accel_bias_sigma_m_s2] * 3 + [c.reset_gyro_bias_sigma_rad_s] * 3
        )
        g = self._priors(k, T, v, bias, cov, c.reset_velocity_sigma_m_s, b_sigma)
        vals = gtsam.Values()
        vals.insert(X(k), to_pose3(T))
        vals.insert(V(k), v)
        vals.insert(B(k), bias)
        self.bias_of[k] = k
        self.smoother.update(g, vals, {X(k): t, V(k): t, B(k): t})
        if self.keep_full:  # the batch problem restarts here too
            self.full_graph.push_back(g)
            self.full_values.insert(vals)
        self.estimates[k] = (T, v, bias)

    # --- vision --------------------------------------------------------------------

    def _add_projection(self, graph, k: int, j: int, cam: int, xy: np.ndarray) -> None:
        graph.add(
            factors.projection_factor(
                k,
                j,
                factors.to_pixels(self.cams[cam], xy),
                self.noise,
                self.K[cam],
                self.body_from_cam[cam],
            )
        )
        self.stats.num_vision_factors += 1
        self._vision_factors += 1

    def _reprojection_px(
        self, T: np.ndarray, point: np.ndarray, cam: int, xy: np.ndarray
    ) -> float:
        cam_from_world = np.linalg.inv(T @ self.cams[cam].body_from_cam)
        pc = cam_from_world[:3, :3] @ point + cam_from_world[:3, 3]
        if pc[2] <= 1e-3:
            return np.inf
        return float(np.linalg.norm(pc[:2] / pc[2] - xy) * self.cams[cam].model.K[0, 0])

    def _new_landmark(self, graph, values, point: np.ndarray) -> int:
        j = self.next_landmark
        self.next_landmark += 1
        values.insert(L(j), point)
        graph.add(factors.landmark_prior(j, point, self.vision.landmark_prior_sigma_m))
        self.points[j] = point
        self.stats.num_landmarks += 1
        return j

    def _stereo_point(
        self, T: np.ndarray, xy: np.ndarray, xy_right: np.ndarray
    ) -> np.ndarray | None:
        assert self.rig is not None
        p = triangulate(self.rig, xy[None], xy_right[None])[0]
        if not (self.vision.min_depth_m < p[2] < self.vision.max_depth_m):
            return None
        world_from_cam = T @ self.cams[0].body_from_cam
        return world_from_cam[:3, :3] @ p + world_from_cam[:3, 3]

    def _mono_point(self, buffer: list[tuple[int, np.ndarray]]) -> np.ndarray | None:
        """Multi-view DLT from buffered keyframe observations and current pose
        estimates."""
        rows, rays = [], []
        for k, xy in buffer:
            cam_from_world = np.linalg.inv(
                self.estimates[k][0] @ self.cams[0].body_from_cam
            )
            P = cam_from_world[:3, :]
            rows += [xy[0] * P[2] - P[0], xy[1] * P[2] - P[1]]
            rays.append(cam_from_world[:3, :3].T @ np.array([xy[0], xy[1], 1.0]))
        a, b = rays[0] / np.linalg.norm(rays[0]), rays[-1] / np.linalg.norm(rays[-1])
        if np.degrees(np.arccos(np.clip(a @ b, -1, 1))) < self.vision.min_parallax_deg:
            return None
        _, _, vt = np.linalg.svd(np.asarray(rows))
        X_h = vt[-1]
        if abs(X_h[3]) < 1e-12:
            return None
        point = X_h[:3] / X_h[3]
        for k, xy in buffer:  # in front of and consistent with every view
            if (
                self._reprojection_px(self.estimates[k][0], point, 0, xy)
                > self.vision.max_reprojection_error_px
            ):
                return None
            cam_from_world = np.linalg.inv(
                self.estimates[k][0] @ self.cams[0].body_from_cam
            )
            depth = (cam_from_world[:3, :3] @ point + cam_from_world[:3, 3])[2]
            if not (self.vision.min_depth_m < depth < self.vision.max_depth_m):
                return None
        return point

    def _vision(
        self,
        k: int,
        t: float,
        T_pred: np.ndarray,
        obs: KeyframeObservations,
        graph,
        values,
        stamps,
    ) -> None:
        oldest = (
            t - 0.8 * self.lag_s
        )  # keyframes older than this may leave the window now
        new_count = 0
        for tid in [
            tid for tid, buf in self.mono.items() if self.times[buf[-1][0]] < oldest
        ]:
            del self.mono[
                tid
            ]  # tracks that ended before the window: forget (memory stays flat)
        for tid, xy, xr in zip(obs.ids.tolist(), obs.xy, obs.xy_right, strict=True):
            j = self.landmarks.get(tid)
            stereo = self.rig is not None and np.all(np.isfinite(xr))
            if j is not None:
                self._known += 1
                if self._reprojection_px(T_pred, self.points[j], 0, xy) > self._gate_px:
                    self._rejected += 1
                    continue
                self._add_projection(graph, k, j, 0, xy)
                if (
                    stereo
                    and self._reprojection_px(T_pred, self.points[j], 1, xr)
                    < self._gate_px
                ):
                    self._add_projection(graph, k, j, 1, xr)
                stamps[L(j)] = t
                continue
            if new_count >= self.vision.max_new_landmarks:
                continue
            if stereo:
                new_count += 1
                point = self._stereo_point(T_pred, xy, xr)
                if point is not None:
                    j = self._new_landmark(graph, values, point)
                    self._add_projection(graph, k, j, 0, xy)
                    self._add_projection(graph, k, j, 1, xr)
                    self.landmarks[tid], stamps[L(j)] = j, t
                continue
            buf = [
                (kk, v) for kk, v in self.mono.get(tid, []) if self.times[kk] >= oldest
            ] + [(k, xy)]
            self.mono[tid] = buf
            if len(buf) < self.vision.min_mono_observations:
                continue
            point = self._mono_point(buf)
            if point is None:
                continue
            new_count += 1
            j = self._new_landmark(graph, values, point)
            for kk, v in buf:
                self._add_projection(graph, kk, j, 0, v)
            self.landmarks[tid], stamps[L(j)] = j, t
            del self.mono[tid]

    # --- public --------------------------------------------------------------------

    def add_keyframe(
        self, t: float, obs: KeyframeObservations, still: bool = False
    ) -> int:
        """Add keyframe at time t; returns its index."""
        k = len(self.times)
        self.times.append(t)
        self._known = self._rejected = self._vision_factors = 0
        self._reset = False
        self._gate_px = self.vision.max_reprojection_error_px
        if k <= self._wide_gate_until:
            self._gate_px *= self.conf.gap_gate_factor
        graph, values, stamps = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
        if k == 0:
            i0 = self.init
            bias = gtsam.imuBias.ConstantBias(i0.accel_bias, i0.gyro_bias)
            graph.push_back(
                self._priors(
                    0,
                    i0.world_from_body,
                    i0.velocity,
                    bias,
                    i0.pose_covariance,
                    i0.velocity_sigma,
                    i0.bias_sigma,
                )
            )
            T_pred, v_pred = i0.world_from_body, i0.velocity
            self.bias_of[0] = 0
            values.insert(B(0), bias)
            stamps[B(0)] = t
        else:
            T_prev, v_prev, bias = self.estimates[k - 1]
            t_prev = self.times[k - 1]
            params = self.params
            if largest_gap_s(self.imu, t_prev, t) > 2.0 / self.imu.rate_hz:
                params = self.bridged_params  # honest: interpolated samples
                # the prediction across the gap is poor, and so is the velocity
                # until the next interval: known landmarks must not be gated out by
                # them for a few keyframes (vision is what re-anchors the state)
                self._wide_gate_until = k + 2
                self._gate_px = (
                    self.vision.max_reprojection_error_px * self.conf.gap_gate_factor
                )
                self.stats.recoveries["imu_gap_bridged"] += 1
                logger.info("IMU gap before keyframe %d (t=%.3f): bridged", k, t)
            pim = preintegrate(
                params,
                self.imu,
                t_prev,
                t,
                bias,
                self.conf.substeps,
                combined=self.combined,
            )
            nav = pim.predict(gtsam.NavState(to_pose3(T_prev), v_prev), bias)
            T_pred, v_pred = nav.pose().matrix(), nav.velocity()
            self._imu(k, t, pim, graph, values, stamps)
            if still and self.zupt.enabled:
                for f in factors.zero_motion(k - 1, k, self.zupt.sigma_velocity, 1e-3):
                    graph.add(f)
                self.stats.zupt_keyframes += 1
        values.insert(X(k), to_pose3(T_pred))
        values.insert(V(k), v_pred)
        stamps.update({X(k): t, V(k): t})
        self.estimates[k] = (T_pred, v_pred, bias)  # provisional, for triangulation
        self._vision(k, t, T_pred, obs, graph, values, stamps)
        if not self._update(graph, values, stamps):
            self._restart(k, t, T_pred, v_pred, bias)
        else:
            self._read_estimate(k)
        self.stats.num_keyframes += 1
        _, v, b = self.estimates[k]
        self.signals = KeyframeSignals(
            t,
            v,
            b.accelerometer(),
            b.gyroscope(),
            self._known,
            self._rejected,
            self._vision_factors,
            self._reset,
        )
        return k

    def _imu(self, k: int, t: float, pim, graph, values, stamps) -> None:
        """IMU factor k-1 -> k and the bias key keyframe k uses (new or shared)."""
        prev = self.bias_of[k - 1]
        bias = self.estimates[k - 1][2]
        if self.conf.bias_model is BiasModel.CONSTANT:
            segment = self.conf.bias_segment_s or self.lag_s
            if t - self.times[prev] < segment:  # same segment: share B(prev)
                self.bias_of[k] = prev
                stamps[B(prev)] = t  # still in use: not marginalized yet
                graph.add(factors.imu_factor(k - 1, k, prev, pim))
                return
        self.bias_of[k] = k
        values.insert(B(k), bias)
        stamps[B(k)] = t
        if self.combined:
            graph.add(factors.combined_imu_factor(k - 1, k, pim))
            return
        graph.add(factors.imu_factor(k - 1, k, prev, pim))
        span = t - self.times[prev]  # random walk since the previous bias key's time
        graph.add(factors.bias_between(prev, k, self.random_walk * np.sqrt(span)))

    def _read_estimate(self, k: int) -> None:
        est = self.smoother.calculateEstimate()
        # states still in the window get their smoothed values; a marginalized state
        # keeps the last one it had (the fixed-lag smoother's output for that time)
        kk = k
        while kk >= 0 and est.exists(X(kk)):
            self.estimates[kk] = (
                est.atPose3(X(kk)).matrix(),
                est.atVector(V(kk)),
                est.atConstantBias(B(self.bias_of[kk])),
            )
            kk -= 1
        for tid, j in list(self.landmarks.items()):
            if est.exists(L(j)):
                self.points[j] = est.atPoint3(L(j))
            else:  # marginalized with the window
                del self.landmarks[tid]

    def state(
        self, k: int
    ) -> tuple[np.ndarray, np.ndarray, gtsam.imuBias.ConstantBias]:
        return self.estimates[k]

    def batch_solution(
        self,
    ) -> dict[int, tuple[np.ndarray, np.ndarray, gtsam.imuBias.ConstantBias]]:
        """Levenberg-Marquardt over every factor added, started at the causal
        estimates."""
        initial = gtsam.Values()
        for key in self.full_values.keys():  # noqa: SIM118 (gtsam.Values is not iterable)
            sym = gtsam.Symbol(key)
            c, i = chr(sym.chr()), sym.index()
            if c == "x" and i in self.estimates:
                initial.insert(key, to_pose3(self.estimates[i][0]))
            elif c == "v" and i in self.estimates:
                initial.insert(key, self.estimates[i][1])
            elif c == "b" and i in self.estimates:
                initial.insert(key, self.estimates[i][2])
            elif c == "l" and i in self.points:
                initial.insert(key, self.points[i])
            else:
                initial.insert(
                    key,
                    self.full_values.atPose3(key)
                    if c == "x"
                    else self.full_values.atVector(key)
                    if c == "v"
                    else self.full_values.atConstantBias(key)
                    if c == "b"
                    else self.full_values.atPoint3(key),
                )
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(50)
        result = gtsam.LevenbergMarquardtOptimizer(
            self.full_graph, initial, params
        ).optimize()
        out = {}
        for k in range(len(self.times)):
            if result.exists(X(k)):
                out[k] = (
                    result.atPose3(X(k)).matrix(),
                    result.atVector(V(k)),
                    result.atConstantBias(B(self.bias_of[k])),
                )
        for j in list(self.points):
            if result.exists(L(j)):
                self.points[j] = result.atPoint3(L(j))
        return out
