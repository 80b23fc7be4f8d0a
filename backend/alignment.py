"""Moving start: visual-inertial alignment of the first keyframes.

When the device does not rest at the start, gravity, velocity, the gyro bias and (mono)
the metric scale come from aligning a short visual structure with the IMU
preintegrated between the same keyframes, the procedure of VINS-Mono (Qin, Li and
Shen, 2018) and ORB-SLAM-VI (Mur-Artal and Tardos, 2017):

1. visual structure over the first keyframes in the first camera's frame c0: mono from
   an essential matrix, triangulation and PnP, up to scale; stereo metric from the
   stereo pairs; both refined by a small bundle adjustment (GTSAM);
2. gyroscope bias: visual relative rotations against preintegrated ones (Gauss-Newton);
3. velocities, gravity (in c0) and scale: linear least squares on the preintegrated
   position and velocity increments;
4. gravity refined on the sphere |g| = 9.81 (two tangent parameters) with the
   accelerometer bias, which gives roll and pitch; yaw stays free (unobservable).

The accelerometer bias is estimated in step 4 under a weak prior (over 1-2 s it is
separable from gravity only through rotation). Every check that fails returns None
with the reason logged, and the caller waits for more keyframes or falls back to the
approximate start.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import gtsam
import numpy as np

from frontend.geometry import inverse, log_so3, make_pose
from frontend.stereo import StereoRig, triangulate
from frontend.types import CameraCalibration, ImuSamples

from .preintegration import preintegrate

logger = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class AlignmentConfig:
    min_window_s: float = 1.0
    """Keyframes must span at least this before an alignment is tried, seconds."""
    max_window_s: float = 4.0
    """No success by then: approximate moving start instead, seconds."""
    min_keyframes: int = 6
    """Keyframes needed for an alignment."""
    min_points: int = 25
    """Triangulated points a keyframe pose (PnP) and the structure need."""
    min_parallax_deg: float = 2.0
    """Mono: median ray angle of the two-view bootstrap, degrees."""
    max_reprojection_px: float = 2.0
    """Inlier threshold of the essential matrix, PnP and triangulation, pixels."""
    max_gravity_error: float = 0.15
    """The unconstrained gravity magnitude must be within this fraction of 9.81."""
    max_scale_error: float = 0.1
    """Stereo: the scale estimated freely must be within this fraction of 1."""
    accel_bias_sigma: float = 0.2
    """Expected accelerometer bias, m/s^2: the prior when it is estimated, else the
    tilt and velocity uncertainty it leaves (an unmodelled bias tilts gravity)."""
    estimate_accel_bias: bool = False
    """Estimate the accelerometer bias with gravity (helps stereo after ~3 s of
    rotation; over 1-2 s of mono it trades with gravity and scale: measured)."""


@dataclass(frozen=True)
class VisualStructure:
    times: np.ndarray  # (n,) keyframe times
    c0_from_cam: np.ndarray  # (n, 4, 4) cam0 poses in the first camera's frame
    metric: bool  # stereo: metric; mono: up to scale
    num_points: int
    rms_px: float  # reprojection RMS after bundle adjustment


@dataclass(frozen=True)
class AlignmentResult:
    world_from_body: np.ndarray  # (4, 4) first keyframe, gravity-aligned, yaw as c0
    velocity: np.ndarray  # (3,) world frame, first keyframe
    gyro_bias: np.ndarray  # (3,)
    accel_bias: np.ndarray  # (3,)
    scale: float  # metres per visual unit (1 for stereo)
    velocity_sigma: float  # m/s, from the least-squares covariance
    tilt_sigma: float  # rad, roll/pitch uncertainty
    gravity_error: float  # relative |g| error before the sphere refinement
    structure: VisualStructure


GRAVITY = 9.81


# --- visual structure --------------------------------------------------------------


def _observations(keyframes) -> list[dict[int, tuple[np.ndarray, np.ndarray]]]:
    """Per keyframe: track id -> (xy, xy_right) normalized coordinates."""
    return [
        {
            int(t): (xy, xr)
            for t, xy, xr in zip(obs.ids, obs.xy, obs.xy_right, strict=True)
        }
        for _, obs in keyframes
    ]


def _triangulate_two(
    cam_from_c0_a: np.ndarray, cam_from_c0_b: np.ndarray, xa: np.ndarray, xb: np.ndarray
) -> np.ndarray:
    X = cv2.triangulatePoints(
        cam_from_c0_a[:3], cam_from_c0_b[:3], xa.T.astype(float), xb.T.astype(float)
    )
    with np.errstate(divide="ignore", invalid="ignore"):  # inf: points at infinity
        return (X[:3] / X[3]).T


def _reprojection(
    cam_from_c0: np.ndarray, points: np.ndarray, xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(errors in normalized units, depths) of c0 points seen at xy."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        pc = points @ cam_from_c0[:3, :3].T + cam_from_c0[:3, 3]
        depth = pc[:, 2]
        err = np.linalg.norm(pc[:, :2] / depth[:, None] - xy, axis=1)
    good = np.isfinite(err) & (depth > 1e-6)
    return np.where(good, err, np.inf), np.where(np.isfinite(depth), depth, -1.0)


def _bootstrap_mono(conf, obs, f_px) -> tuple[int, np.ndarray, dict] | None:
    """Two-view start (j, cam_j_from_c0, points): the pair (0, j) with most parallax."""
    thr = conf.max_reprojection_px / f_px
    best, best_parallax = None, 0.0
    for j in range(1, len(obs)):
        common = sorted(set(obs[0]) & set(obs[j]))
        if len(common) < conf.min_points:
            continue
        x0 = np.array([obs[0][t][0] for t in common])
        xj = np.array([obs[j][t][0] for t in common])
        cv2.setRNGSeed(0)  # repeatable RANSAC (OpenCV's global RNG)
        E, mask = cv2.findEssentialMat(
            x0, xj, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=thr
        )
        if E is None or E.shape != (3, 3):
            continue
        _, R, t, mask = cv2.recoverPose(E, x0, xj, np.eye(3), mask=mask)
        inl = mask.ravel() > 0
        cj = make_pose(R, t.ravel())
        pts = _triangulate_two(np.eye(4), cj, x0[inl], xj[inl])
        e0, d0 = _reprojection(np.eye(4), pts, x0[inl])
        ej, dj = _reprojection(cj, pts, xj[inl])
        good = (d0 > 0) & (dj > 0) & (e0 < thr) & (ej < thr)
        if good.sum() < conf.min_points:
            continue
        rays0 = pts[good] / np.linalg.norm(pts[good], axis=1, keepdims=True)
        raysj = pts[good] - inverse(cj)[:3, 3]
        raysj /= np.linalg.norm(raysj, axis=1, keepdims=True)
        parallax = float(
            np.median(np.degrees(np.arccos(np.clip((rays0 * raysj).sum(1), -1, 1))))
        )
        if parallax > best_parallax:
            ids = np.array(common)[inl][good]
            best_parallax = parallax
            best = j, cj, dict(zip(ids.tolist(), pts[good], strict=True))
    if best_parallax < conf.min_parallax_deg:
        return None  # not enough motion yet
    return best


def _stereo_points(rig, cam_from_c0, frame_obs, conf) -> dict[int, np.ndarray]:
    tids = [t for t, (_, xr) in frame_obs.items() if np.all(np.isfinite(xr))]
    if not tids:
        return {}
    xl = np.array([frame_obs[t][0] for t in tids])
    xr = np.array([frame_obs[t][1] for t in tids])
    pc = triangulate(rig, xl, xr)
    ok = (pc[:, 2] > 0.2) & (pc[:, 2] < 30.0)
    c0_from_cam = inverse(cam_from_c0)
    pw = pc @ c0_from_cam[:3, :3].T + c0_from_cam[:3, 3]
    return {t: p for t, p, k in zip(tids, pw, ok, strict=True) if k}


def _pnp(conf, points, frame_obs, guess, f_px) -> np.ndarray | None:
    tids = [t for t in frame_obs if t in points]
    if len(tids) < conf.min_points:
        return None
    obj = np.array([points[t] for t in tids])
    img = np.array([frame_obs[t][0] for t in tids])
    rvec, _ = cv2.Rodrigues(guess[:3, :3])
    cv2.setRNGSeed(0)  # OpenCV's RANSAC samples from the global RNG: repeatable runs
    ok, rvec, tvec, inliers = cv2.solvePnPRansac(
        obj,
        img,
        np.eye(3),
        None,
        rvec=rvec,
        tvec=guess[:3, 3].copy(),
        useExtrinsicGuess=True,
        reprojectionError=conf.max_reprojection_px / f_px,
        iterationsCount=100,
        flags=cv2.SOLVEPNP_ITERATIVE,
    )
    if not ok or inliers is None or len(inliers) < conf.min_points:
        return None
    R, _ = cv2.Rodrigues(rvec)
    return make_pose(R, tvec.ravel())


def _bundle_adjust(
    poses: dict[int, np.ndarray],
    points: dict[int, np.ndarray],
    obs,
    cams: tuple[CameraCalibration, ...],
    stereo: bool,
    scale_pair: tuple[int, int] | None,
    conf: AlignmentConfig,
) -> tuple[dict[int, np.ndarray], float]:
    """Poses (cam_from_c0) and points refined; returns (poses, RMS pixels)."""
    from gtsam.symbol_shorthand import L, X

    K = cams[0].model.K
    cal = gtsam.Cal3_S2(K[0, 0], K[1, 1], 0.0, K[0, 2], K[1, 2])
    cal1, cam0_from_cam1 = None, None
    if stereo:
        K1 = cams[1].model.K
        cal1 = gtsam.Cal3_S2(K1[0, 0], K1[1, 1], 0.0, K1[0, 2], K1[1, 2])
        cam0_from_cam1 = gtsam.Pose3(
            inverse(cams[0].body_from_cam) @ cams[1].body_from_cam
        )
    noise = gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Huber.Create(1.345),
        gtsam.noiseModel.Isotropic.Sigma(2, 1.0),
    )
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for i, P in poses.items():
        values.insert(X(i), gtsam.Pose3(inverse(P)))  # c0_from_cam
    used = set()
    gate = 3 * conf.max_reprojection_px / K[0, 0]  # PnP outliers stay out
    for i, P in poses.items():
        for t, (xy, xr) in obs[i].items():
            if (
                t not in points
                or _reprojection(P, points[t][None], xy[None])[0][0] > gate
            ):
                continue
            px = xy * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
            graph.add(gtsam.GenericProjectionFactorCal3_S2(px, noise, X(i), L(t), cal))
            if (
                cal1 is not None
                and cam0_from_cam1 is not None
                and np.all(np.isfinite(xr))
            ):
                K1 = cams[1].model.K
                pr = xr * [K1[0, 0], K1[1, 1]] + [K1[0, 2], K1[1, 2]]
                graph.add(
                    gtsam.GenericProjectionFactorCal3_S2(
                        pr, noise, X(i), L(t), cal1, cam0_from_cam1
                    )
                )
            used.add(t)
    for t in used:
        values.insert(L(t), points[t])
    first = min(poses)
    graph.add(
        gtsam.PriorFactorPose3(
            X(first), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
        )
    )
    if scale_pair is not None:  # mono: fix the scale gauge at the bootstrap baseline
        a, b = scale_pair
        d = float(np.linalg.norm(inverse(poses[b])[:3, 3] - inverse(poses[a])[:3, 3]))
        graph.add(
            gtsam.RangeFactorPose3(
                X(a), X(b), d, gtsam.noiseModel.Isotropic.Sigma(1, 1e-4 * d)
            )
        )
    try:
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(30)
        result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    except RuntimeError as exc:  # indeterminate: keep the unrefined structure
        logger.info("alignment: bundle adjustment failed (%s)", str(exc)[:80])
        result = values
    refined = {i: inverse(result.atPose3(X(i)).matrix()) for i in poses}
    for t in used:
        points[t] = result.atPoint3(L(t))
    sq = []
    for i, P in refined.items():
        tids = [t for t in obs[i] if t in points]
        if tids:
            e, _ = _reprojection(
                P,
                np.array([points[t] for t in tids]),
                np.array([obs[i][t][0] for t in tids]),
            )
            sq.append(np.minimum(e * K[0, 0], 10 * conf.max_reprojection_px) ** 2)
    rms = float(np.sqrt(np.mean(np.concatenate(sq)))) if sq else np.inf
    return refined, rms


def visual_structure(
    conf: AlignmentConfig,
    keyframes,
    cams: tuple[CameraCalibration, ...],
    use_stereo: bool,
) -> VisualStructure | None:
    """Camera poses of the keyframes [(t, KeyframeObservations)] in c0, or None."""
    obs = _observations(keyframes)
    f_px = float(cams[0].model.K[0, 0])
    thr = conf.max_reprojection_px / f_px
    rig = StereoRig.from_calibrations(cams[0], cams[1]) if use_stereo else None
    poses: dict[int, np.ndarray] = {0: np.eye(4)}  # cam_from_c0
    scale_pair = None
    if rig is not None:
        points = _stereo_points(rig, np.eye(4), obs[0], conf)
        if len(points) < conf.min_points:
            logger.info(
                "alignment: %d stereo points in the first keyframe", len(points)
            )
            return None
    else:
        boot = _bootstrap_mono(conf, obs, f_px)
        if boot is None:
            logger.info("alignment: no two-view pair with enough parallax yet")
            return None
        j, cj, points = boot
        poses[j] = cj
        scale_pair = (0, j)
    first_seen: dict[int, int] = {}
    for i in range(len(obs)):
        for t in obs[i]:
            first_seen.setdefault(t, i)
    for i in range(1, len(obs)):
        if i not in poses:
            P = _pnp(conf, points, obs[i], poses[i - 1], f_px)
            if P is None:
                logger.info("alignment: PnP failed at keyframe %d of the window", i)
                return None
            poses[i] = P
        if rig is not None:  # new stereo points
            for t, p in _stereo_points(rig, poses[i], obs[i], conf).items():
                points.setdefault(t, p)
            continue
        new = [
            t
            for t in obs[i]
            if t not in points and first_seen[t] < i and first_seen[t] in poses
        ]
        for t in new:  # two-view triangulation from the track's first keyframe
            a = first_seen[t]
            p = _triangulate_two(
                poses[a], poses[i], obs[a][t][0][None], obs[i][t][0][None]
            )[0]
            if not np.all(np.isfinite(p)):  # at infinity (no baseline)
                continue
            ea, da = _reprojection(poses[a], p[None], obs[a][t][0][None])
            ei, di = _reprojection(poses[i], p[None], obs[i][t][0][None])
            ray_a = p - inverse(poses[a])[:3, 3]
            ray_i = p - inverse(poses[i])[:3, 3]
            norms = np.linalg.norm(ray_a) * np.linalg.norm(ray_i)
            cos = ray_a @ ray_i / norms if norms > 0 else 1.0
            if (
                da[0] > 0
                and di[0] > 0
                and ea[0] < thr
                and ei[0] < thr
                and cos < np.cos(np.radians(1.0))
            ):
                points[t] = p
    poses, rms = _bundle_adjust(
        poses, points, obs, cams, rig is not None, scale_pair, conf
    )
    if not np.isfinite(rms) or rms > 2 * conf.max_reprojection_px:
        logger.info("alignment: structure reprojection RMS %.2f px", rms)
        return None
    return VisualStructure(
        np.array([t for t, _ in keyframes]),
        np.stack([inverse(poses[i]) for i in range(len(obs))]),
        rig is not None,
        len(points),
        rms,
    )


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
    """Rows of the alignment system for unknowns [v_0..v_{n-1}, g (3), s (mono)]."""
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
        bp = R_c0_b[i] @ alpha + lever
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
    from .initialization import gravity_aligned_rotation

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
    keyframes,
    cams: tuple[CameraCalibration, ...],
    use_stereo: bool,
    imu: ImuSamples,
    params,
    substeps: int,
) -> AlignmentResult | None:
    """The whole moving start over keyframes [(t, KeyframeObservations)], or None."""
    span = keyframes[-1][0] - keyframes[0][0] if keyframes else 0.0
    if len(keyframes) < conf.min_keyframes or span < conf.min_window_s:
        return None
    # OpenCV's RANSAC spreads hypotheses over its thread pool with per-thread random
    # generators: under load the result changed from run to run (measured), and with
    # it the accept/reject decision. One thread here: repeatable, and cheap.
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        structure = visual_structure(conf, keyframes, cams, use_stereo)
    finally:
        cv2.setNumThreads(threads)
    if structure is None:
        return None
    return align(conf, structure, cams[0].body_from_cam, imu, params, substeps)
