"""Visual-inertial fixed-lag smoother (iSAM2 based) over keyframes, with a batch mode.

States X(k), V(k) per keyframe and bias keys B(k); IMU factors join consecutive
keyframes, as the bias model says (`imu_links.py`: one bias per keyframe with a
random walk, or one per segment); explicit landmarks L(j) with projection factors
(`landmarks.py`). The window is `lag_s` seconds, and at most `max_window_keyframes`
keyframes: older states and landmarks not seen since are marginalized, so cost per
keyframe stays flat. An update Cholesky cannot solve ("indeterminant linear
system") is solved again with QR; only if that fails too does the window restart
from the predicted state with the `reset_*` priors.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, V, X

from frontend.config import StrEnum
from frontend.types import CameraCalibration, ImuSamples

from . import factors, time_offset
from .calibration import (
    EXTRINSICS,
    CalibrationConfig,
    CalibrationRefinement,
    Refinement,
)
from .covariance import pose_covariance
from .factors import to_pose3
from .health import KeyframeSignals
from .imu_links import BiasModel, ImuFactorType, imu_link
from .initialization import InitialState
from .landmarks import Landmarks, VisionConfig
from .noise_model import inflated_params
from .observations import KeyframeObservations
from .preintegration import largest_gap_s, preintegrate

__all__ = ["KeyframeObservations", "SmootherConfig", "VioSmoother", "VisionConfig"]

logger = logging.getLogger(__name__)

State = tuple[np.ndarray, np.ndarray, gtsam.imuBias.ConstantBias]
"""A keyframe's (world_from_body (4, 4), velocity (3,) m/s, bias)."""


class SmootherMode(StrEnum):
    FIXED_LAG = "fixed_lag"
    BATCH = "batch"


@dataclass(frozen=True, kw_only=True)
class SmootherConfig:
    mode: SmootherMode = SmootherMode.FIXED_LAG
    """fixed_lag (causal, bounded cost) or batch (full smoothing at the end)."""
    lag_s: float | None = None
    """Window length, seconds; None: the device file's suggested_lag_s, else 3 s."""
    max_window_keyframes: int = 20
    """The window also ends at this many keyframes (0: only `lag_s` bounds it; a
    mono landmark needs `min_mono_observations` keyframes in the window). On
    the presets' motion 3 s hold 11-13 keyframes and this never binds; on fast
    hand-held motion keyframes come 7-11 a second, and 27-32 of them made each
    update slower for no accuracy (TUM-VI room1/room2 and EuRoC V1_02 motion:
    the same ATE; docs/results.md, "Speed, session 14")."""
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
    relinearize_skip: int = 1
    """iSAM2 checks for relinearization every this many updates."""
    extra_iterations: int = 0
    """Additional iSAM2 updates per keyframe (1 cost a second update for the same
    ATE on the bench sequences, docs/results.md)."""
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
    covariance: bool = False
    """Read each keyframe pose's marginal covariance (`keyframe_covariance.csv`, the
    viewer's ellipsoids; `mobivio run --view` turns it on): the fixed-lag window's
    marginal, in batch mode too (not the batch solve's). Costs 0.5-0.7x of an iSAM2
    update per keyframe (`covariance.py`), hence off by default."""
    td_random_walk_s: float = 5e-5
    """With td a state (`timing.estimate_td`): its random walk between keyframes,
    s per sqrt(s) (a clock that drifts by less than ~0.1 ms per second)."""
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
    covariance_ms: list[float] = field(default_factory=list)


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
        td_prior: tuple[float, float] | None = None,
        calibration: CalibrationConfig | None = None,
    ):
        """td_prior: (td, sigma) in seconds makes the clock offset a state
        (`time_offset.py`); None keeps the frames where they were placed.
        calibration: its `refine` makes cam0's calibration a state
        (`calibration.py`)."""
        self.conf, self.zupt, self.lag_s = conf, zupt, lag_s
        self.td_prior = td_prior
        self.td = td_prior[0] if td_prior is not None else 0.0  # latest estimate, s
        self.tds: dict[int, float] = {}  # keyframe -> its td estimate, s
        self.placements: dict[int, time_offset.Placement] = {}
        # keyframe -> (pose, velocity) at its images' time, what X(k), V(k) hold
        self.image_states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.params, self.imu = params, imu
        self.stats = SmootherStats()
        self.times: list[float] = []
        self.estimates: dict[int, State] = {}
        self.covariances: dict[int, np.ndarray] = {}  # last read, see covariance()
        self.refinement = (
            Refinement(calibration, cameras)
            if calibration is not None
            and calibration.refine is not CalibrationRefinement.OFF
            else None
        )
        self.landmarks = Landmarks(
            vision,
            cameras,
            self._camera_pose,
            self.times.__getitem__,
            self.refinement,
        )
        self.link = imu_link(
            conf.bias_model, conf.imu_factor, params, conf.bias_segment_s or lag_s
        )
        if td_prior is not None:
            self.link.wrap = lambda factor, i, j: time_offset.offset_imu_factor(
                factor, {i: self.placements[i], j: self.placements[j]}
            )
        self.full_graph = gtsam.NonlinearFactorGraph()
        self.full_values = gtsam.Values()
        self.keep_full = conf.mode is SmootherMode.BATCH or conf.also_batch
        self.init = init
        self.bridged_params = inflated_params(params, conf.gap_variance_factor)
        self.signals: KeyframeSignals | None = None  # of the newest keyframe
        self._reset = False
        self._resolved = False  # the last update was solved again with QR
        self._base_gate_px = vision.max_reprojection_error_px
        self._gate_px = self._base_gate_px
        self._wide_gate_until = -1
        self._new_smoother()

    # --- window management ---------------------------------------------------------

    def _camera_pose(self, k: int) -> np.ndarray:
        """Keyframe k's body pose at its images' time (what X(k) holds)."""
        state = self.image_states.get(k)
        return self.estimates[k][0] if state is None else state[0]

    def _place(
        self,
        k: int,
        t: float,
        T: np.ndarray,
        v: np.ndarray,
        bias: gtsam.imuBias.ConstantBias,
        td_placed: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """With td a state: keyframe k's placement, and its state at the images'
        time from (T, v) at the placement time t."""
        if self.td_prior is None:
            return T, v
        motion = time_offset.body_motion(
            self.imu, t, bias, T, np.asarray(self.params.n_gravity)
        )
        self.placements[k] = time_offset.Placement(td_placed, motion)
        T_img, v_img = time_offset.image_state(T, v, self.placements[k], self.td)
        self.image_states[k] = (T_img, v_img)
        return T_img, v_img

    def _add_td(
        self,
        k: int,
        t: float,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        stamps: dict[int, float],
        prior: bool,
    ) -> None:
        """Keyframe k's td state at the latest estimate: with its prior (a window's
        first keyframe), else the random walk from k - 1."""
        assert self.td_prior is not None
        if prior:
            graph.add(time_offset.td_prior(k, self.td, self.td_prior[1]))
        else:
            sigma = self.conf.td_random_walk_s * np.sqrt(t - self.times[k - 1])
            graph.add(time_offset.td_between(k - 1, k, sigma))
        values.insert(time_offset.td_key(k), time_offset.td_value(self.td))
        stamps[time_offset.td_key(k)] = t
        self.tds[k] = self.td

    def _new_smoother(self, factorization: str = "CHOLESKY") -> None:
        p = gtsam.ISAM2Params()
        p.setRelinearizeThreshold(self.conf.relinearize_threshold)
        p.relinearizeSkip = self.conf.relinearize_skip
        # new factors take the slots of marginalized ones: else the graph's empty
        # slots pile up with sequence length, ~330 a keyframe on euroc (gtsam#1452)
        p.findUnusedFactorSlots = True
        p.setFactorization(factorization)
        self.smoother = gtsam.IncrementalFixedLagSmoother(self.lag_s, p)

    def _resolve(
        self,
        factorization: str,
        graph: gtsam.NonlinearFactorGraph | None = None,
        values: gtsam.Values | None = None,
        stamps: dict[int, float] | None = None,
    ) -> bool:
        """Solve the window from scratch in a new smoother: the current one's
        factors (its marginal prior among them), linearization point and key times,
        plus an update's new ones. Keeps the new smoother if that succeeds."""
        old = self.smoother
        held = old.getFactors()
        everything = gtsam.NonlinearFactorGraph()
        for i in range(held.size()):
            if held.exists(i):
                everything.add(held.at(i))
        theta = gtsam.Values(old.getLinearizationPoint())
        times = {int(key): float(t) for key, t in old.timestamps().items()}
        if graph is not None:
            everything.push_back(graph)
        if values is not None:
            theta.insert(values)
        times.update(stamps or {})
        self._new_smoother(factorization)
        try:
            self.smoother.update(everything, theta, times)  # type: ignore[arg-type]
        except RuntimeError:
            self.smoother = old
            return False
        return True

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
        """One update of the window. When iSAM2's Cholesky fails ("indeterminant
        linear system": it loses a pivot eliminating the keys that leave the window
        first, on a well-posed problem; docs/results.md, "Speed, session 12"), the
        window is solved again from scratch with QR, and the next update goes back
        to Cholesky the same way; only if QR fails too is the window reset."""
        start = time.perf_counter()
        rescue = not self._resolved  # the failed smoother will hold the update
        try:
            if self._resolved:  # the last update was QR's: back to Cholesky, else QR
                self._resolved = not self._resolve("CHOLESKY", graph, values, stamps)
                if self._resolved and not self._resolve("QR", graph, values, stamps):
                    raise RuntimeError("the window failed with QR too")
            else:
                # gtsam's stub wants Mapping[SupportsInt, ...]: keys are invariant
                self.smoother.update(graph, values, stamps)  # type: ignore[arg-type]
            for _ in range(self.conf.extra_iterations):
                self.smoother.update()
        except RuntimeError as exc:  # GTSAM's indeterminant system and friends
            # GTSAM's message: an empty line, the problem, the variable
            what = " ".join([ln for ln in str(exc).splitlines() if ln.strip()][:2])
            # the failed smoother holds the update's factors, values and stamps
            if rescue and "ndetermin" in what and self._resolve("QR"):
                self._resolved = True
                logger.info(
                    "smoother update failed at keyframe %d (%s): solved again with QR",
                    len(self.times) - 1,
                    what[:160],
                )
                self.stats.recoveries["indeterminate_resolved"] += 1
            else:
                logger.warning(
                    "smoother update failed at keyframe %d (%s): window reset",
                    len(self.times) - 1,
                    what[:160],
                )
                self.stats.recoveries["indeterminate_system"] += 1
                self._reset, self._resolved = True, False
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
        self.link.start(k)
        stamps = {X(k): t, V(k): t, B(k): t}
        if self.td_prior is not None:
            self._add_td(k, t, g, vals, stamps, prior=True)
        if self.refinement is not None:
            self.refinement.keyframe(k, X(k), T, g, vals, stamps, t)
        g_all, vals_all = gtsam.NonlinearFactorGraph(), gtsam.Values()
        g_all.push_back(g)
        vals_all.insert(vals)
        if self.refinement is not None:  # the calibration's priors again (iSAM2 only:
            # the batch problem has them, and E, K, from its first keyframe)
            self.refinement.start(g_all, vals_all, stamps, t)
        self.smoother.update(g_all, vals_all, stamps)  # type: ignore[arg-type]
        if self.keep_full:  # the batch problem restarts here too
            first = self.refinement is not None and not self.full_values.exists(
                EXTRINSICS
            )  # keyframe 0's update failed: the calibration starts here
            self.full_graph.push_back(g_all if first else g)
            self.full_values.insert(vals_all if first else vals)
        self.estimates[k] = (T, v, bias)

    # --- public --------------------------------------------------------------------

    def add_keyframe(
        self,
        t: float,
        obs: KeyframeObservations,
        still: bool = False,
        td_placed: float = 0.0,
    ) -> int:
        """Add keyframe at time t (its stamp + td_placed); returns its index."""
        k = len(self.times)
        self.times.append(t)
        self._reset = False
        self._gate_px = self._base_gate_px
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
            self.link.start(0)
            values.insert(B(0), bias)
            stamps[B(0)] = t
            T_img, v_img = self._place(0, t, T_pred, v_pred, bias, td_placed)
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
                self._gate_px = self._base_gate_px * self.conf.gap_gate_factor
                self.stats.recoveries["imu_gap_bridged"] += 1
                logger.info("IMU gap before keyframe %d (t=%.3f): bridged", k, t)
            pim = preintegrate(
                params,
                self.imu,
                t_prev,
                t,
                bias,
                self.conf.substeps,
                combined=self.link.combined,
            )
            nav = pim.predict(gtsam.NavState(to_pose3(T_prev), v_prev), bias)
            T_pred, v_pred = nav.pose().matrix(), nav.velocity()
            T_img, v_img = self._place(k, t, T_pred, v_pred, bias, td_placed)
            t_of_key = self.times[self.link.bias_of[k - 1]]
            self.link.link(k, t, t_of_key, pim, bias, graph, values, stamps)
            if still and self.zupt.enabled:
                for f in factors.zero_motion(k - 1, k, self.zupt.sigma_velocity, 1e-3):
                    graph.add(f)
                self.stats.zupt_keyframes += 1
        values.insert(X(k), to_pose3(T_img))
        values.insert(V(k), v_img)
        stamps.update({X(k): t, V(k): t})
        if self.refinement is not None:
            if k == 0:
                self.refinement.start(graph, values, stamps, t)
            self.refinement.keyframe(k, X(k), T_img, graph, values, stamps, t)
        if self.td_prior is not None:
            self._add_td(k, t, graph, values, stamps, prior=k == 0)
        self.estimates[k] = (T_pred, v_pred, bias)  # provisional, for triangulation
        lag = self._window_s(k, t)
        self.smoother.setSmootherLag(lag)
        oldest_t = t - 0.8 * lag  # keyframes older may leave the window now
        counts = self.landmarks.observe(
            k, t, T_img, obs, oldest_t, self._gate_px, graph, values, stamps
        )
        self.stats.num_vision_factors += counts.factors
        self.stats.num_landmarks = self.landmarks.num_created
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
            counts.known,
            counts.rejected,
            counts.factors,
            self._reset,
        )
        return k

    def _window_s(self, k: int, t: float) -> float:
        """The window's length at keyframe k (time t): `lag_s`, or shorter so that
        it holds at most `max_window_keyframes` keyframes."""
        cap = self.conf.max_window_keyframes
        if cap <= 0 or k < cap:
            return self.lag_s
        return min(self.lag_s, t - self.times[k - cap + 1] + 1e-6)

    def _read_estimate(self, k: int) -> None:
        est = self.smoother.calculateEstimate()
        # states still in the window get their smoothed values; a marginalized state
        # keeps the last one it had (the fixed-lag smoother's output for that time)
        if self.td_prior is not None:
            self.td = time_offset.td_of(est, k)
        kk = k
        while kk >= 0 and est.exists(X(kk)):
            self.estimates[kk] = self._state_of(est, kk)
            kk -= 1
        if self.refinement is not None:
            self.refinement.read(est)
            self.landmarks.body_from_cam_matrix = self.refinement.body_from_cams()
        self.landmarks.refresh(est)

    def _state_of(self, est: gtsam.Values, k: int) -> State:
        """Keyframe k's state at its placement time from a solution (with td a
        state, X(k), V(k) are at the images' time: `time_offset.imu_state`)."""
        T, v = est.atPose3(X(k)).matrix(), est.atVector(V(k))
        if self.td_prior is not None:
            self.image_states[k] = (T, v)
            self.tds[k] = time_offset.td_of(est, k)
            T, v = time_offset.imu_state(T, v, self.placements[k], self.tds[k])
        return T, v, est.atConstantBias(B(self.link.bias_of[k]))

    def state(
        self, k: int
    ) -> tuple[np.ndarray, np.ndarray, gtsam.imuBias.ConstantBias]:
        return self.estimates[k]

    def covariance(self, k: int) -> np.ndarray:
        """(6, 6) marginal covariance of X(k)'s pose now (rotation rad, position m,
        body frame; NaN if indeterminate); once X(k) has left the window, the last
        one read (as `state`). Read on demand: it costs an elimination."""
        values = self.smoother.getLinearizationPoint()
        if values.exists(X(k)):
            start = time.perf_counter()
            self.covariances[k] = pose_covariance(
                self.smoother.getFactors(), values, X(k)
            )
            self.stats.covariance_ms.append(1e3 * (time.perf_counter() - start))
        return self.covariances.get(k, np.full((6, 6), np.nan))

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
                initial.insert(key, to_pose3(self._camera_pose(i)))
            elif c == "v" and i in self.image_states:
                initial.insert(key, self.image_states[i][1])
            elif c == "v" and i in self.estimates:
                initial.insert(key, self.estimates[i][1])
            elif c == "d" and i in self.tds:
                initial.insert(key, time_offset.td_value(self.tds[i]))
            elif c == "b" and i in self.estimates:
                initial.insert(key, self.estimates[i][2])
            elif c == "l" and i in self.landmarks.points:
                initial.insert(key, self.landmarks.points[i])
            elif c == "c" and self.refinement is not None and i in self.estimates:
                # calibration.py's camera poses, at the latest refined extrinsics
                initial.insert(key, to_pose3(self._camera_pose(i)) * self.refinement.E)
            elif c == "e" and self.refinement is not None:
                initial.insert(key, self.refinement.E)
            elif c == "k" and self.refinement is not None:
                initial.insert(key, self.refinement.K)
            else:
                initial.insert(
                    key,
                    self.full_values.atPose3(key)
                    if c == "x"
                    else self.full_values.atVector(key)
                    if c == "v"
                    else self.full_values.atConstantBias(key)
                    if c == "b"
                    else self.full_values.atVector(key)
                    if c == "d"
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
                out[k] = self._state_of(result, k)
        self.landmarks.take_batch(result)
        if self.refinement is not None:
            self.refinement.read(result)
        return out

    def calibration_estimate(self) -> tuple[gtsam.Pose3, gtsam.Cal3_S2] | None:
        """cam0's body_from_cam and pinhole as last estimated (the pinhole as
        written unless it is refined); None when nothing is refined."""
        if self.refinement is None:
            return None
        return self.refinement.E, self.refinement.K

    def carry_calibration(self, E: gtsam.Pose3, K: gtsam.Cal3_S2) -> None:
        """Start the calibration variables at earlier estimates (the priors stay
        at the written values)."""
        if self.refinement is not None:
            self.refinement.E, self.refinement.K = E, K
            self.landmarks.body_from_cam_matrix = self.refinement.body_from_cams()

    def calibration_summary(self) -> dict | None:
        """The refined calibration, its posterior sigmas in the final window and
        whether the data saw each part (None: not refined)."""
        if self.refinement is None:
            return None
        if not self.refinement.marginals:
            self.refinement.read_marginals(
                self.smoother.getFactors(), self.smoother.getLinearizationPoint()
            )
        return self.refinement.summary()
