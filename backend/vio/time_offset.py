"""The camera-IMU clock offset td as a state of the smoother (`timing.estimate_td`).

A keyframe stamped t_cam is placed at t_p = t_cam + td_p in the IMU clock, td_p the
estimate when it arrived, and its IMU factors are preintegrated from and to the
placement times. Its images were taken at t_cam + td, td the true offset, and its
states X(k), V(k) are the body's at that time: the vision factors act on them
unchanged. Each IMU factor is evaluated at its keyframes' states moved back to the
placement times, by the body's motion over d = td_p - td from the IMU at t_p
(`offset_imu_factor`):

    X_p = X(k) * S(d),  S = (Exp(phi), u),    V_p = V(k) + R a_b d
    phi = w d + a_w d^2 / 2     (gyro rate w and its rate of change a_w, body
                                 frame, bias removed)
    u   = R^T v d + a_b d^2 / 2 (v the velocity, a_b = accel - bias + R^T g: the
                                 body-frame acceleration)

and td is a state D(k) of each keyframe (milliseconds, so that iSAM2's
relinearization threshold means 0.05 ms), a slow random walk from keyframe to
keyframe (`td_between`: it allows a drifting clock) from a prior given by the config
or the calibration (Kalibr's `timeshift_cam_imu`). One shared variable was tried
first: it joins every keyframe of the window and cost the smoother 10-60 % more
time per update; a chain like the bias's costs one dimension per keyframe.

This is the feature-velocity model of VINS-Mono (Qin & Shen, "Online temporal
calibration for monocular visual-inertial systems", 2018) moved from the
observations to the states: each observation moved by its image velocity times td
becomes the state moved by the body's motion times td, one factor per keyframe
interval instead of one per observation. td is seen wherever the body moves: the
vision poses then differ from the IMU's by ~ (w, v) x (td - td_p). Outputs are the
states at the placement times (`imu_state`), so each stays at its frame's time.

Approximations: second order in d (the third-order rotation term, ~ jerk x d^3 / 6,
is below 1e-5 rad at 20 ms); a_b's gravity term is taken at the rotation of the
keyframe's prediction, and the rates at the bias of its creation.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import D, V, X

from frontend.types import ImuSamples

td_key = D
MS = 1e-3  # D(k) are in milliseconds


@dataclass(frozen=True)
class BodyMotion:
    """The body's motion at a keyframe's placement time, from the IMU."""

    omega: np.ndarray  # (3,) body angular velocity, bias removed, rad/s
    omega_rate: np.ndarray  # (3,) its rate of change, rad/s^2
    accel: np.ndarray  # (3,) body-frame acceleration (gravity included), m/s^2


def body_motion(
    imu: ImuSamples,
    t: float,
    bias: gtsam.imuBias.ConstantBias,
    world_from_body: np.ndarray,
    gravity: np.ndarray,
) -> BodyMotion:
    """The IMU's rate and acceleration at t (linear between samples)."""
    ts = imu.timestamps
    i = int(np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 2))
    s = float(np.clip((t - ts[i]) / (ts[i + 1] - ts[i]), 0.0, 1.0))
    gyro = (1 - s) * imu.gyro[i] + s * imu.gyro[i + 1]
    accel = (1 - s) * imu.accel[i] + s * imu.accel[i + 1]
    rate = (imu.gyro[i + 1] - imu.gyro[i]) / (ts[i + 1] - ts[i])
    R = world_from_body[:3, :3]
    return BodyMotion(
        gyro - bias.gyroscope(),
        rate,
        accel - bias.accelerometer() + R.T @ gravity,
    )


def shift(motion: BodyMotion, R: np.ndarray, v: np.ndarray, delta: float):
    """S(delta) of the module docstring, as (rotation vector phi, translation u)."""
    phi = motion.omega * delta + 0.5 * motion.omega_rate * delta * delta
    u = R.T @ v * delta + 0.5 * motion.accel * delta * delta
    return phi, u


def shifted_pose(
    world_from_body: np.ndarray,
    v: np.ndarray,
    motion: BodyMotion,
    delta: float,
) -> np.ndarray:
    """The body pose delta seconds after world_from_body (4, 4)."""
    phi, u = shift(motion, world_from_body[:3, :3], v, delta)
    S = gtsam.Pose3(gtsam.Rot3.Expmap(phi), u)
    return (gtsam.Pose3(world_from_body) * S).matrix()


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


@dataclass(frozen=True)
class Placement:
    """Where a keyframe's IMU factors take its state: the td it was placed with and
    the body's motion there."""

    td_s: float
    motion: BodyMotion


def shifted_state(
    world_from_body: np.ndarray, v: np.ndarray, motion: BodyMotion, delta: float
) -> tuple[np.ndarray, np.ndarray]:
    """The body's (pose, velocity m/s) delta seconds after (world_from_body, v)."""
    R = world_from_body[:3, :3]
    return shifted_pose(world_from_body, v, motion, delta), v + R @ motion.accel * delta


def imu_state(
    world_from_body: np.ndarray, v: np.ndarray, placement: Placement, td_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The state at the placement time from the state at the images' time (td)."""
    return shifted_state(world_from_body, v, placement.motion, placement.td_s - td_s)


def image_state(
    world_from_body: np.ndarray, v: np.ndarray, placement: Placement, td_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of `imu_state` (to first order in the velocity: a guess)."""
    return shifted_state(world_from_body, v, placement.motion, td_s - placement.td_s)


_DIMS = {"x": 6, "v": 3, "b": 6}  # tangent dimensions by key letter


def offset_imu_factor(
    factor: gtsam.NonlinearFactor, placements: dict[int, Placement]
) -> gtsam.CustomFactor:
    """The IMU factor (a CombinedImuFactor or ImuFactor on X(i), V(i), X(j), V(j)
    and bias keys, its states at the placement times) on the states at the images'
    times and their td keys D(i), D(j): the module docstring. Same error and noise
    model as the factor's."""
    inner: gtsam.CombinedImuFactor | gtsam.ImuFactor = factor  # type: ignore[assignment]
    keys = list(inner.keys())
    symbols = [gtsam.Symbol(key) for key in keys]
    chars = [chr(s.chr()) for s in symbols]
    ends_of = sorted(
        {s.index() for s, c in zip(symbols, chars, strict=True) if c == "x"}
    )
    rows = int(inner.dim())
    where = {
        (c, s.index()): n for n, (c, s) in enumerate(zip(chars, symbols, strict=True))
    }
    # evaluateError fills these in place (the factor's own Jacobians)
    blocks = [np.zeros((rows, _DIMS[c]), order="F") for c in chars]
    # the last linearization: its inputs, error and Jacobians. iSAM2 relinearizes
    # every factor at each of this smoother's updates (a batch step: a keyframe
    # touches most landmarks), but most variables keep their linearization point,
    # so most calls see the inputs of the last one; Python is the cost here
    last: dict = {"inputs": None}

    def error(this, values: gtsam.Values, H) -> np.ndarray:
        raw = {}  # keyframe -> (X(k), V(k), D(k)) as stored
        biases = []
        for sym, c, key in zip(symbols, chars, keys, strict=True):
            if c == "b":
                biases.append(values.atConstantBias(key))
            elif (k := sym.index()) not in raw:
                raw[k] = (
                    values.atPose3(X(k)),
                    values.atVector(V(k)),
                    values.atVector(td_key(k))[0],
                )
        inputs = np.concatenate(
            [
                np.concatenate([X_k.matrix()[:3].ravel(), v, [td]])
                for X_k, v, td in raw.values()
            ]
            + [b.vector() for b in biases]
        ).tobytes()
        if inputs == last["inputs"]:  # the same point: the same answer
            if H is not None:
                for n, block in enumerate(last["H"]):
                    H[n] = block
            return last["e"]
        ends = {}  # keyframe -> (X_k, R, v, d, phi, Rphi, S)
        args: list = []
        b_iter = iter(biases)
        for sym, c in zip(symbols, chars, strict=True):
            if c == "b":
                args.append(next(b_iter))
                continue
            k = sym.index()
            if k not in ends:
                X_k, v, td = raw[k]
                place = placements[k]
                d = place.td_s - td * MS
                R = X_k.rotation().matrix()
                phi, u = shift(place.motion, R, v, d)
                Rphi = gtsam.Rot3.Expmap(phi)
                S = gtsam.Pose3(Rphi, u)
                ends[k] = (X_k, R, v, d, phi, Rphi, S)
            X_k, R, v, d, phi, Rphi, S = ends[k]
            if c == "x":
                args.append(X_k * S)
            else:
                args.append(v + R @ placements[k].motion.accel * d)
        if H is None:
            return inner.evaluateError(*args)
        e = inner.evaluateError(*args, *blocks)
        out = [b.copy() for b in blocks]
        H_td = {}
        for k, (_, R, v, d, phi, Rphi, S) in ends.items():
            motion = placements[k].motion
            nx, nv = where[("x", k)], where[("v", k)]
            A_P, A_v = blocks[nx], blocks[nv]
            M = np.zeros((6, 6))
            M[:3, :3] = gtsam.Rot3.ExpmapDerivative(phi)
            M[3:, 3:] = Rphi.matrix().T
            AM = A_P @ M
            H_x = A_P @ S.inverse().AdjointMap()
            H_x[:, :3] += AM[:, 3:] @ _skew(R.T @ v * d)  # u through R^T
            H_x[:, :3] -= A_v @ R @ _skew(motion.accel) * d  # R a_b d
            out[nx] = H_x
            out[nv] = A_v + AM[:, 3:] @ R.T * d
            # d(d)/d(td) = -MS
            dq = np.concatenate(
                [motion.omega + motion.omega_rate * d, R.T @ v + motion.accel * d]
            )
            H_td[k] = -(AM @ dq + A_v @ (R @ motion.accel))[:, None] * MS
        out += [H_td[k] for k in ends_of]
        for n, block in enumerate(out):
            H[n] = block
        last.update(inputs=inputs, e=e, H=out)
        return e

    return gtsam.CustomFactor(
        inner.noiseModel(), [*keys, *(td_key(k) for k in ends_of)], error
    )


def td_prior(k: int, td_s: float, sigma_s: float) -> gtsam.PriorFactorVector:
    return gtsam.PriorFactorVector(
        td_key(k),
        np.array([td_s / MS]),
        gtsam.noiseModel.Isotropic.Sigma(1, sigma_s / MS),
    )


def td_between(i: int, j: int, sigma_s: float) -> gtsam.BetweenFactorVector:
    """td's random walk from keyframe i to j (sigma over the interval, s)."""
    return gtsam.BetweenFactorVector(
        td_key(i),
        td_key(j),
        np.zeros(1),
        gtsam.noiseModel.Isotropic.Sigma(1, sigma_s / MS),
    )


def td_value(td_s: float) -> np.ndarray:
    return np.array([td_s / MS])


def td_of(values: gtsam.Values, k: int) -> float:
    """Keyframe k's td in seconds from a solution."""
    return float(values.atVector(td_key(k))[0]) * MS


BOUND_SIGMA_S = 1e-4
"""The td bound's wall: beyond it, this sigma per second of excess (a hard limit
in effect, still smooth for the solver)."""


def td_bound(k: int, center_s: float, span_s: float) -> gtsam.CustomFactor:
    """Keyframe k's td kept within center +- span (the placement's limits,
    `frontend.clock`): zero error and Jacobian inside, a steep wall outside, so the
    shift model (second order in td - td_placed) is never used beyond where frames
    can be placed."""

    def error(this, values: gtsam.Values, H) -> np.ndarray:
        x = float(values.atVector(td_key(k))[0]) * MS - center_s
        excess = abs(x) - span_s
        if H is not None:
            H[0] = np.array([[np.sign(x) * MS / BOUND_SIGMA_S if excess > 0 else 0.0]])
        return np.array([max(excess, 0.0) / BOUND_SIGMA_S])

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(1), [td_key(k)], error)
