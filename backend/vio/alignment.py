"""Moving start: visual-inertial alignment of the first keyframes.

When the device does not rest at the start, gravity, velocity, the gyro bias and (mono)
the metric scale come from aligning a short visual structure with the IMU
preintegrated between the same keyframes, the procedure of VINS-Mono (Qin, Li and
Shen, 2018) and ORB-SLAM-VI (Mur-Artal and Tardos, 2017):

1. visual structure over a window of keyframes in its first camera's frame c0
   (`structure.py`): mono from the pair with most parallax anywhere in the window,
   triangulation and PnP, up to scale; stereo metric from the stereo pairs; both
   refined by a small bundle adjustment (GTSAM);
2. gyroscope bias: visual relative rotations against preintegrated ones (Gauss-Newton);
3. velocities, gravity (in c0) and scale: linear least squares on the preintegrated
   position and velocity increments;
4. gravity refined on the sphere |g| = 9.81 (two tangent parameters) with the
   accelerometer bias, which gives roll and pitch; yaw stays free (unobservable).

The accelerometer bias is estimated in step 4 under a weak prior (over 1-2 s it is
separable from gravity only through rotation). Every check that fails returns None
with the reason logged; the caller slides its keyframe buffer and tries again as
keyframes arrive, and only falls back to the approximate start after `give_up_s`.
"""

from __future__ import annotations

import logging

import cv2
import gtsam
import numpy as np

from frontend.geometry import gravity_aligned_rotation, inverse, log_so3, make_pose
from frontend.types import CameraCalibration, ImuSamples

from .alignment_types import AlignmentConfig, AlignmentResult, VisualStructure
from .observations import Keyframe
from .preintegration import preintegrate
from .structure import visual_structure

logger = logging.getLogger(__name__)


GRAVITY = 9.81


# --- inertial alignment ------------------------------------------------------------


def _tangent_basis(g: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal vectors perpendicular to g."""
    a = g / np.linalg.norm(g)
    tmp = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    b1 = np.cross(a, tmp)
    b1 /= np.linalg.norm(b1)
    return np.column_stack([b1, np.cross(a, b1)])


def _body_rotations(
    structure: VisualStructure, body_from_cam: np.ndarray
) -> np.ndarray:
    """(n, 3, 3) body orientations in the first camera's frame c0 (R_c0_body)."""
    return structure.c0_from_cam[:, :3, :3] @ inverse(body_from_cam)[:3, :3]


def estimate_gyro_bias(
    structure: VisualStructure,
    body_from_cam: np.ndarray,
    imu: ImuSamples,
    params,
    substeps: int,
    iterations: int = 3,
) -> np.ndarray:
    """Gyro bias making preintegrated rotations match the visual ones (Gauss-Newton)."""
    R_c0_b = _body_rotations(structure, body_from_cam)
    bg = np.zeros(3)
    eps = 1e-4
    for _ in range(iterations):
        H, g = np.zeros((3, 3)), np.zeros(3)
        for i in range(len(R_c0_b) - 1):
            t0, t1 = structure.times[i], structure.times[i + 1]
            dR_vis = R_c0_b[i].T @ R_c0_b[i + 1]

            def residual(b: np.ndarray, t0=t0, t1=t1, dR_vis=dR_vis) -> np.ndarray:
                bias = gtsam.imuBias.ConstantBias(np.zeros(3), b)
                pim = preintegrate(params, imu, t0, t1, bias, substeps, combined=False)
                return log_so3(pim.deltaRij().matrix().T @ dR_vis)

            r = residual(bg)
            J = np.column_stack([(residual(bg + eps * e) - r) / eps for e in np.eye(3)])
            H += J.T @ J
            g += J.T @ r
        bg = bg - np.linalg.solve(H + 1e-12 * np.eye(3), g)
    return bg


def _linear_rows(structure, body_from_cam, pims, scale_known: bool):
    """Rows of the alignment system for unknowns [v_0..v_{n-1}, g (3), s (mono)].

    In c0, camera i sits at s p_i with orientation R_i (c0_from_cam), and the body
    origin at p_b,i = s p_i + R_i p_cb, p_cb being the body origin in camera
    coordinates. The preintegrated increments (alpha, beta) in body i satisfy

        R_b,i alpha = p_b,i+1 - p_b,i - v_i dt - g dt^2 / 2
                    = s (p_i+1 - p_i) + (R_i+1 - R_i) p_cb - v_i dt - g dt^2 / 2
        R_b,i beta  = v_i+1 - v_i - g dt

    with g the gravity vector in c0 (pointing down). The unknowns stay on the left:
    s dp - v_i dt - g dt^2 / 2 = R_b,i alpha - lever, lever = (R_i+1 - R_i) p_cb.
    """
    n = len(structure.times)
    R_c0_c = structure.c0_from_cam[:, :3, :3]
    p_c = structure.c0_from_cam[:, :3, 3]
    R_c0_b = _body_rotations(structure, body_from_cam)
    p_cb = inverse(body_from_cam)[:3, 3]  # body origin in camera coordinates
    nx = 3 * n + 3 + (0 if scale_known else 1)
    A, b, w = [], [], []
    for i, pim in enumerate(pims):
        dt = pim.deltaTij()
        alpha, beta = pim.deltaPij(), pim.deltaVij()
        cov = np.diag(pim.preintMeasCov())
        lever = (R_c0_c[i + 1] - R_c0_c[i]) @ p_cb
        Ap = np.zeros((3, nx))
        Ap[:, 3 * i : 3 * i + 3] = -dt * np.eye(3)
        Ap[:, 3 * n : 3 * n + 3] = -0.5 * dt * dt * np.eye(3)
        bp = R_c0_b[i] @ alpha - lever
        if scale_known:
            bp = bp - (p_c[i + 1] - p_c[i])
        else:
            Ap[:, -1] = p_c[i + 1] - p_c[i]
        Av = np.zeros((3, nx))
        Av[:, 3 * i : 3 * i + 3] = -np.eye(3)
        Av[:, 3 * (i + 1) : 3 * (i + 1) + 3] = np.eye(3)
        Av[:, 3 * n : 3 * n + 3] = -dt * np.eye(3)
        bv = R_c0_b[i] @ beta
        A += [Ap, Av]
        b += [bp, bv]
        # preintegration noise plus a floor for the visual positions (~5 mm, ~1 cm/s)
        w += [1 / np.sqrt(cov[3:6] + 0.005**2), 1 / np.sqrt(cov[6:9] + 0.01**2)]
    return np.vstack(A), np.concatenate(b), np.concatenate(w), R_c0_b


def align(
    conf: AlignmentConfig,
    structure: VisualStructure,
    body_from_cam: np.ndarray,
    imu: ImuSamples,
    params,
    substeps: int,
) -> AlignmentResult | None:
    """Gravity, velocity, gyro bias and scale from structure and IMU, or None."""
    bg = estimate_gyro_bias(structure, body_from_cam, imu, params, substeps)
    bias = gtsam.imuBias.ConstantBias(np.zeros(3), bg)
    t = structure.times
    pims = [
        preintegrate(params, imu, t[i], t[i + 1], bias, substeps, combined=False)
        for i in range(len(t) - 1)
    ]
    n = len(t)
    scale_known = structure.metric
    A, b, w, R_c0_b = _linear_rows(structure, body_from_cam, pims, scale_known)
    Aw, bw = A * w[:, None], b * w
    x, *_ = np.linalg.lstsq(Aw, bw, rcond=None)
    g = x[3 * n : 3 * n + 3]
    gravity_error = abs(np.linalg.norm(g) - GRAVITY) / GRAVITY
    if gravity_error > conf.max_gravity_error:
        logger.info("alignment: |g| = %.2f m/s^2 before refinement", np.linalg.norm(g))
        return None
    if not scale_known and x[-1] <= 0:
        logger.info("alignment: negative scale %.3g", x[-1])
        return None
    if scale_known:  # stereo: check the metric structure against the IMU's scale
        free = _free_scale(structure, body_from_cam, pims)
        if abs(free - 1) > conf.max_scale_error:
            logger.info("alignment: stereo scale %.3f disagrees with the IMU", free)
            return None
    # refine gravity on the sphere (g = 9.81 * g_dir + B dg) together with the
    # accelerometer bias (linearized preintegration, weak prior: separable from
    # gravity only through rotation, so it must not be left free)
    J_ba = _accel_bias_rows(structure, imu, params, substeps, bg, pims, R_c0_b)
    sigma_ba = conf.accel_bias_sigma

    def system(g_dir: np.ndarray, with_ba: bool):
        """Rows for [v, dg (2), s (mono), ba (with_ba)] around g = 9.81 g_dir."""
        Bt = _tangent_basis(g_dir)
        cols = [A[:, : 3 * n], A[:, 3 * n : 3 * n + 3] @ Bt, A[:, 3 * n + 3 :]]
        A2 = np.hstack(cols + ([J_ba] if with_ba else []))
        b2 = b - A[:, 3 * n : 3 * n + 3] @ (GRAVITY * g_dir)
        w2 = w
        if with_ba:  # prior rows: ba ~ N(0, sigma_ba^2)
            prior = np.zeros((3, A2.shape[1]))
            prior[:, -3:] = np.eye(3)
            A2, b2 = np.vstack([A2, prior]), np.concatenate([b2, np.zeros(3)])
            w2 = np.concatenate([w, np.full(3, 1 / sigma_ba)])
        return A2 * w2[:, None], b2 * w2, Bt

    estimate_ba = conf.estimate_accel_bias and sigma_ba > 0
    g_dir = g / np.linalg.norm(g)
    for _ in range(4):
        Aw2, bw2, Bt = system(g_dir, estimate_ba)
        y, *_ = np.linalg.lstsq(Aw2, bw2, rcond=None)
        g_dir = GRAVITY * g_dir + Bt @ y[3 * n : 3 * n + 2]
        g_dir /= np.linalg.norm(g_dir)
    g = GRAVITY * g_dir
    resid = Aw2 @ y - bw2
    sigma2 = max(float(resid @ resid / max(len(resid) - len(y), 1)), 1.0)
    # covariance with the accelerometer bias as a (prior-bounded) unknown even when it
    # is not estimated: an unmodelled bias tilts gravity and skews the velocities
    Aw_c, _, _ = system(g_dir, sigma_ba > 0)
    cov = sigma2 * np.linalg.pinv(Aw_c.T @ Aw_c)
    ba = y[-3:] if estimate_ba else np.zeros(3)
    v0 = y[:3]
    scale = 1.0 if scale_known else float(y[3 * n + 2])
    if scale <= 0:
        return None
    R_w_c0 = gravity_aligned_rotation(-g)  # c0 frame -> world, gravity along -z
    T = make_pose(R_w_c0 @ R_c0_b[0], np.zeros(3))
    velocity_sigma = float(np.sqrt(np.trace(cov[:3, :3]) / 3))
    tilt_sigma = float(
        np.sqrt(np.trace(cov[3 * n : 3 * n + 2, 3 * n : 3 * n + 2]) / 2) / GRAVITY
    )
    return AlignmentResult(
        world_from_body=T,
        velocity=R_w_c0 @ v0,
        gyro_bias=bg,
        accel_bias=ba,
        scale=scale,
        velocity_sigma=velocity_sigma,
        tilt_sigma=tilt_sigma,
        gravity_error=float(gravity_error),
        structure=structure,
    )


def _accel_bias_rows(structure, imu, params, substeps, bg, pims, R_c0_b) -> np.ndarray:
    """(rows, 3) columns of the alignment system for an accelerometer bias change."""
    t, eps = structure.times, 1e-3
    blocks = []
    for i, pim in enumerate(pims):
        J = np.zeros((6, 3))
        for a in range(3):
            bias = gtsam.imuBias.ConstantBias(eps * np.eye(3)[a], bg)
            p = preintegrate(
                params, imu, t[i], t[i + 1], bias, substeps, combined=False
            )
            J[:3, a] = -R_c0_b[i] @ (p.deltaPij() - pim.deltaPij()) / eps
            J[3:, a] = -R_c0_b[i] @ (p.deltaVij() - pim.deltaVij()) / eps
        blocks.append(J)
    return np.vstack(blocks)


def _free_scale(structure, body_from_cam, pims) -> float:
    """Solve the mono system on a metric structure: its scale should come out ~1."""
    A, b, w, _ = _linear_rows(structure, body_from_cam, pims, scale_known=False)
    x, *_ = np.linalg.lstsq(A * w[:, None], b * w, rcond=None)
    return float(x[-1])


def visual_inertial_alignment(
    conf: AlignmentConfig,
    keyframes: list[Keyframe],
    cams: tuple[CameraCalibration, ...],
    use_stereo: bool,
    imu: ImuSamples,
    params,
    substeps: int,
) -> AlignmentResult | None:
    """The whole moving start over the keyframes (or a contiguous run of them), or
    None. The result's `structure.times[0]` is the keyframe it starts."""
    span = keyframes[-1][0] - keyframes[0][0] if keyframes else 0.0
    if len(keyframes) < conf.min_keyframes or span < conf.min_window_s:
        return None
    # OpenCV's RANSAC spreads hypotheses over its thread pool with per-thread random
    # generators: under load the result changed from run to run (measured), and with
    # it the accept/reject decision. One thread here: repeatable, and cheap.
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        structure = visual_structure(conf, keyframes, cams, use_stereo, imu)
    finally:
        cv2.setNumThreads(threads)
    if structure is None:
        return None
    return align(conf, structure, cams[0].body_from_cam, imu, params, substeps)
