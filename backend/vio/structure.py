"""Visual structure of a short window of keyframes: step 1 of the moving start.

Mono: the keyframe pair with the most parallax *anywhere* in the window seeds the
structure from an essential matrix. Pairs are ranked first by a cheap parallax that
has the rotation removed with the gyro (a start that only rotates has large flow but
no parallax), then the best few are solved. The other keyframes are posed by PnP
outward from the pair, and points are triangulated as they gain parallax; the result
is up to scale. Stereo: metric points from the best-covered keyframe's stereo pairs,
PnP outward, new stereo points as keyframes are posed. Where PnP fails the structure
ends on that side: the posed run around the seed is kept if it is long enough. A
small bundle adjustment (GTSAM) refines both; the poses are returned in the frame
c0 of the first posed keyframe.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import cv2
import numpy as np

from frontend.geometry import StereoRig, exp_so3, inverse, make_pose, triangulate
from frontend.types import CameraCalibration, ImuSamples

from .alignment_types import AlignmentConfig, VisualStructure
from .bundle import bundle_adjust
from .observations import Keyframe, Obs
from .preintegration import interval_samples

logger = logging.getLogger(__name__)


def _observations(keyframes: list[Keyframe]) -> list[Obs]:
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


def _rays(xy: np.ndarray) -> np.ndarray:
    r = np.column_stack([xy, np.ones(len(xy))])
    return r / np.linalg.norm(r, axis=1, keepdims=True)


def gyro_camera_rotations(
    imu: ImuSamples, times: np.ndarray, body_from_cam: np.ndarray
) -> np.ndarray:
    """(n, 3, 3) camera orientations R_c0_ci from the gyro alone (zero bias)."""
    R_b0_b = [np.eye(3)]
    for t0, t1 in zip(times[:-1], times[1:], strict=True):
        knots, gyro, _ = interval_samples(imu, t0, t1)
        R = R_b0_b[-1]
        steps = exp_so3(0.5 * (gyro[1:] + gyro[:-1]) * np.diff(knots)[:, None])
        for dR in steps:
            R = R @ dR
        R_b0_b.append(R)
    R_bc = body_from_cam[:3, :3]
    return np.stack([R_bc.T @ R @ R_bc for R in R_b0_b])


def rank_pairs(
    obs: list[Obs], R_c0_c: np.ndarray, min_points: int
) -> list[tuple[float, int, int]]:
    """(median rotation-free parallax in degrees, i, j) of every keyframe pair with
    enough common tracks, best first."""
    ranked = []
    for j in range(1, len(obs)):
        for i in range(j):
            common = obs[i].keys() & obs[j].keys()
            if len(common) < min_points:
                continue
            xi = np.array([obs[i][t][0] for t in common])
            xj = np.array([obs[j][t][0] for t in common])
            R_cj_ci = R_c0_c[j].T @ R_c0_c[i]
            cos = (_rays(xj) * (_rays(xi) @ R_cj_ci.T)).sum(1)
            angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
            ranked.append((float(np.median(angle)), i, j))
    return sorted(ranked, reverse=True)


def two_view(
    conf: AlignmentConfig, obs_a: Obs, obs_b: Obs, f_px: float
) -> tuple[np.ndarray, dict[int, np.ndarray], float] | None:
    """(cam_b_from_cam_a with a unit baseline, points in a, median parallax deg)."""
    thr = conf.max_reprojection_px / f_px
    common = sorted(obs_a.keys() & obs_b.keys())
    if len(common) < conf.min_points:
        return None
    xa = np.array([obs_a[t][0] for t in common])
    xb = np.array([obs_b[t][0] for t in common])
    cv2.setRNGSeed(0)  # repeatable RANSAC (OpenCV's global RNG)
    E, mask = cv2.findEssentialMat(
        xa, xb, np.eye(3), method=cv2.RANSAC, prob=0.999, threshold=thr
    )
    if E is None or E.shape != (3, 3):
        return None
    _, R, t, mask = cv2.recoverPose(E, xa, xb, np.eye(3), mask=mask)
    inl = mask.ravel() > 0
    cb = make_pose(R, t.ravel())
    pts = _triangulate_two(np.eye(4), cb, xa[inl], xb[inl])
    ea, da = _reprojection(np.eye(4), pts, xa[inl])
    eb, db = _reprojection(cb, pts, xb[inl])
    good = (da > 0) & (db > 0) & (ea < thr) & (eb < thr)
    if good.sum() < conf.min_points:
        return None
    rays_a = pts[good] / np.linalg.norm(pts[good], axis=1, keepdims=True)
    rays_b = pts[good] - inverse(cb)[:3, 3]
    rays_b /= np.linalg.norm(rays_b, axis=1, keepdims=True)
    cos = np.clip((rays_a * rays_b).sum(1), -1, 1)
    parallax = float(np.median(np.degrees(np.arccos(cos))))
    ids = np.array(common)[inl][good]
    return cb, dict(zip(ids.tolist(), pts[good], strict=True)), parallax


def _bootstrap_mono(
    conf: AlignmentConfig, obs: list[Obs], R_c0_c: np.ndarray, f_px: float
) -> tuple[int, int, np.ndarray, dict[int, np.ndarray]] | None:
    """(i, j, cam_j_from_cam_i, points in cam i) of the best solvable pair."""
    best = None
    ranked = rank_pairs(obs, R_c0_c, conf.min_points)
    for proxy, i, j in ranked[: conf.max_bootstrap_pairs]:
        if proxy < 0.5 * conf.min_parallax_deg:
            break
        res = two_view(conf, obs[i], obs[j], f_px)
        if res is None or res[2] < conf.min_parallax_deg:
            continue
        if best is None or res[2] > best[0]:
            best = res[2], i, j, res[0], res[1]
    if best is None:
        top = f"{ranked[0][0]:.2f} deg" if ranked else "no pair with enough tracks"
        logger.info("alignment: no two-view pair with enough parallax yet (%s)", top)
        return None
    return best[1], best[2], best[3], best[4]


def _stereo_points(
    rig: StereoRig, cam_from_c0: np.ndarray, frame_obs: Obs
) -> dict[int, np.ndarray]:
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


def _pnp(
    conf: AlignmentConfig,
    points: dict[int, np.ndarray],
    frame_obs: Obs,
    guess: np.ndarray,
    f_px: float,
) -> np.ndarray | None:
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


def _triangulate_new(
    poses: dict[int, np.ndarray],
    points: dict[int, np.ndarray],
    obs: list[Obs],
    k: int,
    thr: float,
) -> None:
    """Points of keyframe k's tracks from the farthest posed keyframe that saw them."""
    for t, (xy, _) in obs[k].items():
        if t in points:
            continue
        others = [i for i in poses if i != k and t in obs[i]]
        if not others:
            continue
        a = max(others, key=lambda i: abs(i - k))
        xa = obs[a][t][0]
        p = _triangulate_two(poses[a], poses[k], xa[None], xy[None])[0]
        if not np.all(np.isfinite(p)):  # at infinity (no baseline)
            continue
        ea, da = _reprojection(poses[a], p[None], xa[None])
        ek, dk = _reprojection(poses[k], p[None], xy[None])
        ray_a = p - inverse(poses[a])[:3, 3]
        ray_k = p - inverse(poses[k])[:3, 3]
        norms = np.linalg.norm(ray_a) * np.linalg.norm(ray_k)
        cos = ray_a @ ray_k / norms if norms > 0 else 1.0
        if min(da[0], dk[0]) > 0 and max(ea[0], ek[0]) < thr and cos < COS_1DEG:
            points[t] = p


COS_1DEG = float(np.cos(np.radians(1.0)))


def _distance_to(k: int) -> Callable[[int], int]:
    return lambda i: abs(i - k)


def _pose_outward(
    conf: AlignmentConfig,
    obs: list[Obs],
    poses: dict[int, np.ndarray],
    points: dict[int, np.ndarray],
    rig: StereoRig | None,
    f_px: float,
) -> tuple[int, int] | None:
    """PnP for the keyframes around the seed poses; returns the posed run (lo, hi)."""
    thr = conf.max_reprojection_px / f_px
    lo, hi = min(poses), max(poses)
    order = [k for k in range(lo + 1, hi) if k not in poses]
    forward, backward = list(range(hi + 1, len(obs))), list(range(lo - 1, -1, -1))
    for side, ks in (("inner", order), ("forward", forward), ("backward", backward)):
        for k in ks:
            near = min(poses, key=_distance_to(k))
            P = _pnp(conf, points, obs[k], poses[near], f_px)
            if P is None:
                if side == "inner":
                    logger.info("alignment: PnP failed inside the seed pair")
                    return None
                logger.info("alignment: PnP failed at keyframe %d of the window", k)
                break
            poses[k] = P
            if rig is not None:
                for t, p in _stereo_points(rig, P, obs[k]).items():
                    points.setdefault(t, p)
            else:
                _triangulate_new(poses, points, obs, k, thr)
    return min(poses), max(poses)  # contiguous: each side stops at its first failure


def visual_structure(
    conf: AlignmentConfig,
    keyframes: list[Keyframe],
    cams: tuple[CameraCalibration, ...],
    use_stereo: bool,
    imu: ImuSamples,
) -> VisualStructure | None:
    """Camera poses of (a contiguous run of) the keyframes in c0, or None."""
    obs = _observations(keyframes)
    times = np.array([t for t, _ in keyframes])
    f_px = float(cams[0].model.K[0, 0])
    rig = StereoRig.from_calibrations(cams[0], cams[1]) if use_stereo else None
    poses: dict[int, np.ndarray] = {}  # cam_from_cseed
    scale_pair = None
    if rig is not None:
        counts = [len(_stereo_points(rig, np.eye(4), o)) for o in obs]
        seed = int(np.argmax(counts))
        if counts[seed] < conf.min_points:
            logger.info("alignment: at most %d stereo points", counts[seed])
            return None
        poses[seed] = np.eye(4)
        points = _stereo_points(rig, np.eye(4), obs[seed])
    else:
        R_c0_c = gyro_camera_rotations(imu, times, cams[0].body_from_cam)
        boot = _bootstrap_mono(conf, obs, R_c0_c, f_px)
        if boot is None:
            return None
        i, j, cj, points = boot
        poses[i], poses[j] = np.eye(4), cj
        scale_pair = (i, j)
    span = _pose_outward(conf, obs, poses, points, rig, f_px)
    if span is None:
        return None
    lo, hi = span
    if hi - lo + 1 < conf.min_keyframes or times[hi] - times[lo] < conf.min_window_s:
        logger.info(
            "alignment: structure spans %d keyframes (%.2f s) only",
            hi - lo + 1,
            times[hi] - times[lo],
        )
        return None
    # re-express in the first posed keyframe's camera frame c0
    c0_from_seed = poses[lo]
    poses = {k: P @ inverse(c0_from_seed) for k, P in poses.items()}
    R, t = c0_from_seed[:3, :3], c0_from_seed[:3, 3]
    points = {tid: R @ p + t for tid, p in points.items()}
    poses, rms = bundle_adjust(
        poses, points, obs, cams, rig is not None, scale_pair, conf
    )
    if not np.isfinite(rms) or rms > 2 * conf.max_reprojection_px:
        logger.info("alignment: structure reprojection RMS %.2f px", rms)
        return None
    return VisualStructure(
        times[lo : hi + 1],
        np.stack([inverse(poses[k]) for k in range(lo, hi + 1)]),
        rig is not None,
        len(points),
        rms,
    )
