"""The window solver: a visual-inertial fixed-lag smoother (iSAM2) over keyframes,
with a batch mode.

It owns the core states, X(k), V(k) per keyframe and the bias keys B(.), and the IMU
factors that join consecutive keyframes as the bias model says (`imu_links.py`: one
bias per keyframe with a random walk, or one per segment), with zero-velocity
factors at rest (`zupt.py`). Everything else a keyframe brings - landmarks, the
clock offset, the calibration - is a `window.Contributor` given in `WindowInputs`;
the solver calls their hooks and never looks inside them. The window is `lag_s`
seconds, and at most `max_window_keyframes` keyframes: older states and landmarks
not seen since are marginalized, so cost per keyframe stays flat. An update
Cholesky cannot solve ("indeterminant linear system") is solved again with QR; only
if that fails too does the window restart from the predicted state with the
`reset_*` priors.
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
from frontend.config_ranges import COUNT, Range, between, nonneg, pos, ranged
from frontend.types import ImuSamples

from . import factors
from .covariance import pose_covariance
from .factors import to_pose3
from .imu_links import BiasModel, ImuFactorType, imu_link
from .initialization import InitialState
from .noise_model import inflated_params
from .observations import KeyframeObservations
from .preintegration import largest_gap_s, preintegrate
from .window import Contributor, GraphDelta, KeyframeContext
from .zupt import ZuptConfig

__all__ = [
    "KeyframeObservations",
    "SmootherConfig",
    "VioSmoother",
    "WindowInputs",
    "ZuptConfig",
]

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
    lag_s: float | None = ranged(None, pos(3600))
    """Window length, seconds; None: the device file's suggested_lag_s, else 3 s."""
    max_window_keyframes: int = ranged(20, between(0, 1_000_000))
    """The window also ends at this many keyframes (0: only `lag_s` bounds it; a
    mono landmark needs `min_mono_observations` keyframes in the window). On
    the presets' motion 3 s hold 11-13 keyframes and this never binds; on fast
    hand-held motion keyframes come 7-11 a second, and 27-32 of them made each
    update slower for no accuracy (TUM-VI room1/room2 and EuRoC V1_02 motion:
    the same ATE; scripts/bench_backend.py,
    docs/log/2026-12-24-speed-sessions-7-21.md)."""
    bias_model: BiasModel = BiasModel.RANDOM_WALK
    """random_walk: one bias per keyframe, random walk between consecutive ones;
    constant: one bias shared by every keyframe of a segment (`bias_segment_s`), so it
    is constant across the window; segments are joined by the random walk."""
    imu_factor: ImuFactorType = ImuFactorType.COMBINED
    """For random_walk: combined (CombinedImuFactor) or imu (ImuFactor + bias
    between-factor). The constant model always uses ImuFactor on the shared bias."""
    bias_segment_s: float | None = ranged(None, pos(3600))
    """Length of a constant-bias segment, seconds; None: the window length."""
    substeps: int = ranged(4, between(1, 100))
    """Integration steps per IMU sample interval (first-order error at low rates)."""
    relinearize_threshold: float = ranged(0.05, nonneg())
    """iSAM2 relinearization threshold."""
    relinearize_skip: int = ranged(1, COUNT)
    """iSAM2 checks for relinearization every this many updates."""
    extra_iterations: int = ranged(0, between(0, 100))
    """Additional iSAM2 updates per keyframe (1 cost a second update for the same
    ATE on the bench sequences, docs/log/2026-12-24-speed-sessions-7-21.md)."""
    max_imu_gap_s: float = ranged(0.25, pos(3600))
    """Longest IMU gap bridged (by interpolation, with `gap_variance_factor`); a
    longer one ends the segment and the run re-initializes after it, seconds."""
    gap_variance_factor: float = ranged(100.0, Range(1.0, 1e6))
    """White-noise variance factor of an IMU interval bridged across a gap of more
    than two sample periods (the interpolated samples are a guess)."""
    gap_gate_factor: float = ranged(10.0, Range(1.0, 1e6))
    """The reprojection gate of the keyframe after a bridged gap, and of the next
    two, is this many times wider (their IMU predictions are poor)."""
    also_batch: bool = False
    """Fixed-lag runs also solve the batch problem, for comparison."""
    covariance: bool = False
    """Read each keyframe pose's marginal covariance (`keyframe_covariance.csv`, the
    viewer's ellipsoids; `mobivio run --view` turns it on): the fixed-lag window's
    marginal, in batch mode too (not the batch solve's). Costs 0.5-0.7x of an iSAM2
    update per keyframe (`covariance.py`), hence off by default."""
    td_random_walk_s: float = ranged(5e-5, pos(1))
    """With td a state (`timing.estimate_td`): its random walk between keyframes,
    s per sqrt(s) (a clock that drifts by less than ~0.1 ms per second)."""
    reset_rotation_sigma_rad: float = ranged(0.01, pos(10))
    """After an indeterminate update the window restarts from the predicted state
    with these priors: rotation, rad..."""
    reset_position_sigma_m: float = ranged(0.05, pos())
    """...position, m..."""
    reset_velocity_sigma_m_s: float = ranged(0.2, pos())
    """...velocity, m/s..."""
    reset_accel_bias_sigma_m_s2: float = ranged(0.1, pos())
    """...accelerometer bias, m/s^2..."""
    reset_gyro_bias_sigma_rad_s: float = ranged(0.01, pos())
    """...and gyro bias, rad/s."""


@dataclass
class SmootherStats:
    num_keyframes: int = 0
    num_landmarks: int = 0  # filled from the windows' landmarks (pipeline)
    num_vision_factors: int = 0  # likewise
    recoveries: Counter = field(default_factory=Counter)
    zupt_keyframes: int = 0
    update_ms: list[float] = field(default_factory=list)
    covariance_ms: list[float] = field(default_factory=list)


@dataclass(frozen=True, kw_only=True)
class WindowInputs:
    """Everything one window solver is built from."""

    conf: SmootherConfig
    zupt: ZuptConfig
    lag_s: float  # the window's length, seconds
    params: gtsam.PreintegrationCombinedParams
    imu: ImuSamples
    init: InitialState  # the first keyframe's state and its priors
    gate_px: float  # known landmarks' reprojection gate (wider after IMU gaps)
    contributors: tuple[Contributor, ...] = ()  # in the order their hooks run


class VioSmoother:
    """One window's solver: feed `add_keyframe`, read `state(k)` (a `WindowView` for
    its contributors)."""

    def __init__(self, inputs: WindowInputs):
        conf = inputs.conf
        self.conf, self.zupt, self.lag_s = conf, inputs.zupt, inputs.lag_s
        self.params, self.imu, self.init = inputs.params, inputs.imu, inputs.init
        self.contributors = inputs.contributors
        self.stats = SmootherStats()
        self.times: list[float] = []
        self.estimates: dict[int, State] = {}  # at each keyframe's time
        # keyframe -> (pose, velocity) at its images' time: what X(k), V(k) hold
        self.image_states: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.covariances: dict[int, np.ndarray] = {}  # last read, see covariance()
        self.link = imu_link(
            conf.bias_model,
            conf.imu_factor,
            inputs.params,
            conf.bias_segment_s or self.lag_s,
        )
        self.full = GraphDelta()  # every factor and value added, for the batch solve
        self.keep_full = conf.mode is SmootherMode.BATCH or conf.also_batch
        self._batch_begun = False  # the batch problem holds the window's `begin`
        self.bridged_params = inflated_params(inputs.params, conf.gap_variance_factor)
        self.reset = False  # the last keyframe's update failed: the window restarted
        self._resolved = False  # the last update was solved again with QR
        self._base_gate_px = inputs.gate_px
        self._gate_px = self._base_gate_px
        self._wide_gate_until = -1
        self._new_smoother()

    # --- WindowView ----------------------------------------------------------------

    def time(self, k: int) -> float:
        return self.times[k]

    def image_pose(self, k: int) -> np.ndarray:
        """Keyframe k's body pose at its images' time (what X(k) holds)."""
        return self.image_states[k][0]

    # --- the solver ----------------------------------------------------------------

    def _new_smoother(self, factorization: str = "CHOLESKY") -> None:
        p = gtsam.ISAM2Params()
        p.setRelinearizeThreshold(self.conf.relinearize_threshold)
        p.relinearizeSkip = self.conf.relinearize_skip
        # new factors take the slots of marginalized ones: else the graph's empty
        # slots pile up with sequence length, ~330 a keyframe on euroc (gtsam#1452)
        p.findUnusedFactorSlots = True
        p.setFactorization(factorization)
        self.smoother = gtsam.IncrementalFixedLagSmoother(self.lag_s, p)

    def _resolve(self, factorization: str, delta: GraphDelta | None = None) -> bool:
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
        if delta is not None:
            everything.push_back(delta.graph)
            theta.insert(delta.values)
            times.update(delta.stamps)
        self._new_smoother(factorization)
        try:
            self.smoother.update(everything, theta, times)  # type: ignore[arg-type]
        except RuntimeError:
            self.smoother = old
            return False
        return True

    def _update(self, delta: GraphDelta) -> bool:
        """One update of the window. When iSAM2's Cholesky fails ("indeterminant
        linear system": it loses a pivot eliminating the keys that leave the window
        first, on a well-posed problem; measured on euroc_s3,
        docs/log/2026-12-24-speed-sessions-7-21.md), the window is solved again
        from scratch with QR, and the next update goes back to Cholesky the same
        way; only if QR fails too is the window reset."""
        start = time.perf_counter()
        rescue = not self._resolved  # the failed smoother will hold the update
        try:
            if self._resolved:  # the last update was QR's: back to Cholesky, else QR
                self._resolved = not self._resolve("CHOLESKY", delta)
                if self._resolved and not self._resolve("QR", delta):
                    raise RuntimeError("the window failed with QR too")
            else:
                # gtsam's stub wants Mapping[SupportsInt, ...]: keys are invariant
                self.smoother.update(delta.graph, delta.values, delta.stamps)  # type: ignore[arg-type]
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
                self.reset, self._resolved = True, False
                return False
        finally:
            self.stats.update_ms.append(1e3 * (time.perf_counter() - start))
        if self.keep_full:
            self.full.graph.push_back(delta.graph)
            self.full.values.insert(delta.values)
        return True

    def _priors(
        self,
        k: int,
        t: float,
        T: np.ndarray,
        v: np.ndarray,
        bias: gtsam.imuBias.ConstantBias,
        pose_cov: np.ndarray,
        v_sigma: float,
        b_sigma: np.ndarray,
    ) -> GraphDelta:
        """A window's first keyframe: priors on X(k), V(k), B(k) and its bias key."""
        delta = GraphDelta()
        for f in factors.state_priors(k, T, v, bias, pose_cov, v_sigma, b_sigma):
            delta.add(f)
        self.link.start(k)
        delta.insert(B(k), bias, t)
        return delta

    def _contribute(
        self, kf: KeyframeContext, delta: GraphDelta
    ) -> tuple[GraphDelta, GraphDelta]:
        """The contributors' part of a keyframe: (`begin`'s at a window's first
        keyframe, `keyframe`'s), added to `delta` in that order."""
        opening, own = GraphDelta(), GraphDelta()
        for c in self.contributors:
            if kf.first:
                c.begin(kf.t, opening)
            c.keyframe(kf, own)
        delta.extend(opening)
        delta.extend(own)
        return opening, own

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
        for contributor in self.contributors:
            contributor.restarted()
        c = self.conf
        cov = np.diag(
            [c.reset_rotation_sigma_rad**2] * 3 + [c.reset_position_sigma_m**2] * 3
        )
        b_sigma = np.array(
            [c.reset_accel_bias_sigma_m_s2] * 3 + [c.reset_gyro_bias_sigma_rad_s] * 3
        )
        core = self._priors(k, t, T, v, bias, cov, c.reset_velocity_sigma_m_s, b_sigma)
        core.insert(X(k), to_pose3(T), t)
        core.insert(V(k), v, t)
        kf = KeyframeContext(k, t, T, True, None, self._gate_px, t, self)
        delta = GraphDelta()
        delta.extend(core)
        opening, own = self._contribute(kf, delta)
        self.smoother.update(delta.graph, delta.values, delta.stamps)  # type: ignore[arg-type]
        if self.keep_full:  # the batch problem restarts here too, and it holds the
            # window's opening variables once (from its first keyframe)
            self.full.extend(core)
            if not self._batch_begun:
                self.full.extend(opening)
            self.full.extend(own)
        self._batch_begun = True
        self.estimates[k] = (T, v, bias)

    def _to_image(
        self,
        k: int,
        t: float,
        T: np.ndarray,
        v: np.ndarray,
        bias: gtsam.imuBias.ConstantBias,
    ) -> tuple[np.ndarray, np.ndarray]:
        for contributor in self.contributors:
            T, v = contributor.to_image_state(k, t, T, v, bias)
        self.image_states[k] = (T, v)
        return T, v

    def _wrap(self, factor: gtsam.NonlinearFactor, i: int, j: int):
        for contributor in self.contributors:
            factor = contributor.wrap_imu_factor(factor, i, j)
        return factor

    # --- public --------------------------------------------------------------------

    def add_keyframe(
        self, t: float, obs: KeyframeObservations, still: bool = False
    ) -> int:
        """Add keyframe at time t (in the IMU clock); returns its index."""
        k = len(self.times)
        self.times.append(t)
        self.reset = False
        self._gate_px = self._base_gate_px
        if k <= self._wide_gate_until:
            self._gate_px *= self.conf.gap_gate_factor
        if k == 0:
            i0 = self.init
            bias = gtsam.imuBias.ConstantBias(i0.accel_bias, i0.gyro_bias)
            T_pred, v_pred = i0.world_from_body, i0.velocity
            delta = self._priors(
                0,
                t,
                T_pred,
                v_pred,
                bias,
                i0.pose_covariance,
                i0.velocity_sigma,
                i0.bias_sigma,
            )
            T_img, v_img = self._to_image(0, t, T_pred, v_pred, bias)
        else:
            delta = GraphDelta()
            T_prev, v_prev, bias = self.estimates[k - 1]
            pim = self._preintegrate(k, self.times[k - 1], t, bias)
            nav = pim.predict(gtsam.NavState(to_pose3(T_prev), v_prev), bias)
            T_pred, v_pred = nav.pose().matrix(), nav.velocity()
            T_img, v_img = self._to_image(k, t, T_pred, v_pred, bias)
            t_of_key = self.times[self.link.bias_of[k - 1]]
            self.link.link(
                k, t, t_of_key, pim, bias, delta.graph, delta.values, delta.stamps,
                wrap=self._wrap,
            )  # fmt: skip
            if still and self.zupt.enabled:
                for f in factors.zero_motion(k - 1, k, self.zupt.sigma_velocity, 1e-3):
                    delta.add(f)
                self.stats.zupt_keyframes += 1
        delta.insert(X(k), to_pose3(T_img), t)
        delta.insert(V(k), v_img, t)
        self.estimates[k] = (T_pred, v_pred, bias)  # provisional, for triangulation
        lag = self._window_s(k, t)
        self.smoother.setSmootherLag(lag)
        oldest_t = t - 0.8 * lag  # keyframes older may leave the window now
        kf = KeyframeContext(k, t, T_img, k == 0, obs, self._gate_px, oldest_t, self)
        self._contribute(kf, delta)
        if not self._update(delta):
            self._restart(k, t, T_pred, v_pred, bias)
        else:
            self._batch_begun = self._batch_begun or self.keep_full
            self._read_estimate(k)
        self.stats.num_keyframes += 1
        return k

    def _preintegrate(self, k: int, t_prev: float, t: float, bias):
        """The IMU from keyframe k - 1 to k; an interval with a gap is bridged."""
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
        return preintegrate(
            params, self.imu, t_prev, t, bias, self.conf.substeps,
            combined=self.link.combined,
        )  # fmt: skip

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
        kk = k
        while kk >= 0 and est.exists(X(kk)):
            self.estimates[kk] = self._state_of(est, kk)
            kk -= 1
        for contributor in self.contributors:
            contributor.read(est, k)

    def _state_of(self, est: gtsam.Values, k: int) -> State:
        """Keyframe k's state at its time from a solution (X(k), V(k) are at its
        images' time: the contributors map them back)."""
        T, v = est.atPose3(X(k)).matrix(), est.atVector(V(k))
        self.image_states[k] = (T, v)
        for contributor in self.contributors:
            T, v = contributor.from_image_state(k, T, v, est)
        return T, v, est.atConstantBias(B(self.link.bias_of[k]))

    def state(self, k: int) -> State:
        return self.estimates[k]

    def window_factors(self) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        """The window's factors (with its marginal prior) and linearization point."""
        return self.smoother.getFactors(), self.smoother.getLinearizationPoint()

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

    def batch_solution(self) -> dict[int, State]:
        """Levenberg-Marquardt over every factor added, started at the latest
        estimates: the core states here, every other family by its contributor."""
        initial = gtsam.Values(self.full.values)
        for k in self.estimates:
            if initial.exists(X(k)):
                initial.update(X(k), to_pose3(self.image_states[k][0]))
            if initial.exists(V(k)):
                initial.update(V(k), self.image_states[k][1])
            if initial.exists(B(k)):  # B(k) is created by keyframe k
                initial.update(B(k), self.estimates[k][2])
        for contributor in self.contributors:
            contributor.batch_initial(initial, self)
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(50)
        result = gtsam.LevenbergMarquardtOptimizer(
            self.full.graph, initial, params
        ).optimize()
        out = {}
        for k in range(len(self.times)):
            if result.exists(X(k)):
                out[k] = self._state_of(result, k)
        for contributor in self.contributors:
            contributor.take_batch(result)
        return out
