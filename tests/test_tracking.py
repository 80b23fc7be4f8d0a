import logging
import shutil
from dataclasses import replace

import cv2
import numpy as np
import pytest

from frontend.datasets import load_sequence
from frontend.geometry import StereoRig
from frontend.sim.scene import make_texture
from frontend.tracking.klt import KltConfig, track
from frontend.tracking.refine import (
    _small_group_affines,
    local_affines,
    neighbour_affines,
)
from frontend.tracking.tracker import FrontendConfig, SkipConfig, run_frontend
from frontend.types import CameraModel, FrameStatus, Tracks

from .conftest import run_cli, shared


def test_klt_recovers_known_shift(rng):
    image = np.clip(make_texture(480, 640, rng), 0, 255).astype(np.uint8)
    shift = np.array([3.3, -1.7])
    M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    moved = cv2.warpAffine(image, M, (640, 480), flags=cv2.INTER_CUBIC)
    pts = cv2.goodFeaturesToTrack(image, 100, 0.01, 10).reshape(-1, 2).astype(float)
    pts = pts[
        (pts[:, 0] > 30) & (pts[:, 0] < 610) & (pts[:, 1] > 30) & (pts[:, 1] < 450)
    ]
    new, ok = track(KltConfig(), image, moved, pts)
    assert ok.mean() > 0.95
    np.testing.assert_allclose(np.median(new[ok] - pts[ok], axis=0), shift, atol=0.05)


@pytest.mark.parametrize("seed", [0, 3])
def test_backward_check_with_few_levels_drops_occluded_tracks(seed):
    """A third of the features' patches are replaced in the second image (an
    occluder): the forward-backward check with the backward pass at 1 level (the
    default, `klt.backward_levels=1`) or 0 keeps about as few wrong tracks as at the
    forward pass's 3: measured 8-13 and 9-15 against 7-14 of ~150 points over five
    textures, where no check keeps 64-79; tracks far from any occluder stay
    (measured 96-100 %)."""
    rng = np.random.default_rng(seed)
    image = np.clip(make_texture(480, 640, rng), 0, 255).astype(np.uint8)
    other = np.clip(make_texture(480, 640, rng), 0, 255).astype(np.uint8)
    shift = np.array([3.3, -1.7])
    M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    moved = cv2.warpAffine(image, M, (640, 480), flags=cv2.INTER_CUBIC)
    pts = cv2.goodFeaturesToTrack(image, 200, 0.01, 10).reshape(-1, 2).astype(float)
    pts = pts[(np.abs(pts - (320, 240)) < (280, 200)).all(axis=1)]
    bad = np.zeros(len(pts), bool)
    bad[::3] = True
    for x, y in (pts[bad] + shift).round().astype(int):
        moved[y - 12 : y + 13, x - 12 : x + 13] = other[
            y - 12 : y + 13, x - 12 : x + 13
        ]
    near = np.linalg.norm(pts[:, None] - pts[bad][None], axis=2)
    near[bad] = np.inf
    clear = ~bad & (near.min(axis=1) > 30)

    def wrong_and_clear_kept(**kw) -> tuple[int, float]:
        uv, ok = track(KltConfig(**kw), image, moved, pts, image_size=(640, 480))
        right = np.linalg.norm(uv - pts - shift, axis=1) < 0.5
        return int((ok & ~right).sum()), float(ok[clear].mean())

    assert bad.sum() > 40 and clear.sum() > 30
    assert KltConfig().backward_levels == 1
    wrong3, _ = wrong_and_clear_kept(backward_levels=None)  # the forward's 3 levels
    for levels in (1, 0):
        wrong, kept = wrong_and_clear_kept(backward_levels=levels)
        assert wrong <= 20 and kept >= 0.95
        assert wrong <= wrong3 + 5
    uv, ok = track(KltConfig(), image, moved, pts, image_size=(640, 480),
                   check_backward=False)  # fmt: skip
    assert (ok & (np.linalg.norm(uv - pts - shift, axis=1) >= 0.5)).sum() > 40


def test_klt_follows_a_fast_roll_from_the_gyro_homography(rng):
    """A 10 deg turn about the optical axis plus a (3.3, -2.7) px shift the gyro
    does not know, rendered with cubic interpolation: from the previous image warped
    by the rotation's homography (bilinear) KLT finds the true positions within
    0.05 px median (measured 0.014-0.016 over five textures, p90 0.027-0.032);
    translational KLT from the same gyro guess is 0.88-0.99 px off."""
    tex = np.clip(make_texture(480, 640, rng), 0, 255).astype(np.uint8)
    centre = (319.5, 239.5)
    A = cv2.getRotationMatrix2D(centre, 10.0, 1.0)
    moved = A.copy()
    moved[:, 2] += (3.3, -2.7)
    image1 = cv2.warpAffine(
        tex, moved, (640, 480), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT
    )
    p0 = cv2.goodFeaturesToTrack(tex, 200, 0.01, 10).reshape(-1, 2).astype(float)
    p0 = p0[(np.abs(p0 - centre) < (220, 150)).all(axis=1)]
    truth = p0 @ moved[:, :2].T + moved[:, 2]
    guess = p0 @ A[:, :2].T + A[:, 2]  # the gyro's prediction: rotation only
    H = np.vstack([A, [0.0, 0.0, 1.0]])
    uv, ok = track(KltConfig(), tex, image1, p0, guess, (640, 480), prewarp=H)
    err = np.linalg.norm(uv - truth, axis=1)
    assert ok.mean() > 0.97 and len(p0) > 50
    assert np.median(err[ok]) < 0.05 and np.percentile(err[ok], 90) < 0.1
    uv, ok = track(KltConfig(), tex, image1, p0, guess, (640, 480))
    assert np.median(np.linalg.norm(uv - truth, axis=1)[ok]) > 0.3


def test_prewarp_only_from_the_roll_threshold():
    """The tracker asks for the pre-warp only when the gyro turns the camera about
    its optical axis by `klt.prewarp_min_deg` or more, and the homography it fits
    maps each track to its gyro-predicted position (a pinhole: within 5e-5 px)."""
    from types import SimpleNamespace

    from frontend.geometry import exp_so3
    from frontend.tracking.tracker import _Frontend

    K = np.array([[450.0, 0, 320], [0, 450.0, 240], [0, 0, 1]])
    uv = np.random.default_rng(1).uniform((0, 0), (640, 480), (40, 2))
    fe = SimpleNamespace(conf=FrontendConfig())

    def predicted(R):
        rays = np.hstack([uv, np.ones((len(uv), 1))]) @ np.linalg.inv(K).T @ R
        px = rays @ K.T
        return px[:, :2] / px[:, 2:]

    for deg, expect in ((1.9, False), (2.1, True), (-5.0, True)):
        R = exp_so3(np.radians([0.5, -0.3, deg]))
        guess = predicted(R)
        H = _Frontend._prewarp(fe, R, uv, guess)  # type: ignore[arg-type]
        assert (H is not None) == expect, deg
        if H is not None:
            mapped = cv2.perspectiveTransform(uv.reshape(-1, 1, 2), H).reshape(-1, 2)
            assert np.abs(mapped - guess).max() < 5e-5  # measured 1.3e-5 px
    off = SimpleNamespace(
        conf=replace(FrontendConfig(), klt=KltConfig(prewarp_min_deg=0))
    )
    R = exp_so3(np.radians([0.0, 0.0, 10.0]))
    assert _Frontend._prewarp(off, R, uv, predicted(R)) is None  # type: ignore[arg-type]


def test_neighbour_affines_recover_a_known_affine(rng):
    A = np.array([[1.05, 0.1], [-0.08, 0.97]])
    src = rng.uniform(0, 600, (200, 2))
    dst = src @ A.T + [5, -3]
    est = neighbour_affines(src, dst)
    np.testing.assert_allclose(est, np.broadcast_to(A, est.shape), atol=1e-6)


def test_small_anchor_groups_get_their_own_homographys_affine(rng):
    """Points of several anchor groups, each moved by its own affine (a homography
    findHomography recovers exactly), undistorted and projected in one batch: each
    point gets its group's linear part (analytic; within 4e-7, measured 1.2e-7:
    findHomography's own fit), a group of fewer than 8 points
    the identity (too few for a homography)."""
    model = CameraModel.from_intrinsics(640, 480, [500, 500, 319.5, 239.5])
    motions = [
        np.array([[1.03, 0.06], [-0.05, 0.98]]),
        np.array([[0.97, -0.1], [0.12, 1.01]]),
        np.array([[1.0, 0.0], [0.0, 1.0]]),
    ]
    group = np.repeat([0, 1, 2, 3], [9, 10, 9, 5])
    uv = rng.uniform([40, 40], [600, 440], (len(group), 2))
    moved = uv.copy()
    for g, A in enumerate(motions):
        sel = group == g
        moved[sel] = (uv[sel] - [320, 240]) @ A.T + [320 + 4 * g, 240 - 3 * g]
    moved[group == 3] += [2.0, 1.0]
    est = _small_group_affines(model, uv, moved, group, 500.0)
    for g, A in enumerate(motions):
        np.testing.assert_allclose(
            est[group == g], np.broadcast_to(A, (sum(group == g), 2, 2)), atol=4e-7
        )
    np.testing.assert_allclose(
        est[group == 3], np.broadcast_to(np.eye(2), (5, 2, 2)), atol=5e-14
    )


def test_gyro_rotation_over_any_interval_of_a_constant_rate():
    """A constant body rate (200 Hz samples over 10 s): the rotation between any
    two times, also between samples, before the first and across the whole record,
    is Rodrigues' exp(w (t1 - t0)) (analytic) within 1e-13 (measured 2.8e-14), both
    integrated per call and from the orientations integrated once; an empty interval
    the identity."""
    from scipy.spatial.transform import Rotation

    from frontend.tracking.gyro import GyroIntegrator, body_rotation
    from frontend.types import ImuSamples

    w = np.array([0.4, -1.1, 0.7])
    t = np.arange(0.0, 10.0, 0.005)
    imu = ImuSamples(t, np.tile(w, (len(t), 1)), np.zeros((len(t), 3)))
    once = GyroIntegrator(imu)
    for t0, t1 in [
        (1.0012, 1.0317),
        (0.0, 9.995),
        (3.0, 3.2),
        (-0.1, 0.013),
        (9.9, 10.3),
        (4.0011, 4.0013),
    ]:
        expected = Rotation.from_rotvec(w * (t1 - t0)).as_matrix()
        np.testing.assert_allclose(body_rotation(imu, t0, t1), expected, atol=1e-13)
        np.testing.assert_allclose(once.rotation(t0, t1), expected, atol=1e-13)
    np.testing.assert_array_equal(body_rotation(imu, 2.0, 2.0), np.eye(3))
    np.testing.assert_array_equal(once.rotation(2.0, 2.0), np.eye(3))


def test_gyro_integrated_once_matches_integration_per_call_on_a_varying_rate():
    """A gyro whose rate swings by 3 rad/s at 1-7 Hz, 400 Hz irregular samples over
    60 s: `GyroIntegrator.rotation` (prefix products of the steps) agrees with
    `body_rotation` (the same trapezoid steps multiplied per call) within 1e-13
    over 500 random intervals up to 1.5 s, also across and beyond the record's ends
    (measured 3.3e-14; the identity is up to 1.85 off)."""
    from frontend.tracking.gyro import GyroIntegrator, body_rotation
    from frontend.types import ImuSamples

    rng = np.random.default_rng(3)
    t = 1.7e9 + np.cumsum(rng.uniform(0.002, 0.003, 24000))
    f = np.array([1.0, 3.3, 7.0])
    gyro = 3.0 * np.sin(2 * np.pi * f * (t - t[0])[:, None] + [0.0, 1.0, 2.0])
    imu = ImuSamples(t, gyro, np.zeros_like(gyro))
    once = GyroIntegrator(imu)
    worst = far = 0.0
    for _ in range(500):
        t0 = t[0] + rng.uniform(-0.5, 61.0)
        t1 = t0 + rng.uniform(0.0, 1.5)
        R = body_rotation(imu, t0, t1)
        worst = max(worst, np.abs(once.rotation(t0, t1) - R).max())
        far = max(far, np.abs(R - np.eye(3)).max())
    assert worst < 1e-13
    assert far > 1.0


def test_local_affine_of_identity_homography_is_identity():
    model = CameraModel.from_intrinsics(
        752, 480, [458, 457, 367, 248], "radial-tangential", [-0.28, 0.07, 2e-4, 2e-5]
    )
    uv = np.array([[100.0, 100.0], [400.0, 250.0], [700.0, 450.0]])
    np.testing.assert_allclose(
        local_affines(model, uv, np.eye(3)),
        np.broadcast_to(np.eye(2), (3, 2, 2)),
        atol=1e-6,
    )


@pytest.fixture(scope="module")
def frontend_run(sim_stereo_seq):
    seq = load_sequence(sim_stereo_seq)
    tracks, stats = run_frontend(FrontendConfig(), seq)
    return seq, tracks, stats


def test_streamed_track_table_equals_in_memory(frontend_run, tmp_path):
    """tracks_file= spills rows to disk as they come; the file holds the same table."""
    seq, tracks, stats = frontend_run
    path = tmp_path / "tracks.npz"
    none, streamed_stats = run_frontend(FrontendConfig(), seq, tracks_file=path)
    assert none is None and not (tmp_path / "tracks.npz.rows").exists()
    loaded = Tracks.load(path)
    for name, value in tracks.__dict__.items():
        np.testing.assert_array_equal(getattr(loaded, name), value, err_msg=name)
    assert streamed_stats.median_track_length == stats.median_track_length
    assert streamed_stats.mean_features_per_frame == stats.mean_features_per_frame


def test_tracks_follow_the_true_image_motion(sim_stereo_seq, frontend_run):
    from frontend.sim.oracle import SimulationOracle, track_accuracy

    _, tracks, stats = frontend_run
    acc = track_accuracy(SimulationOracle(sim_stereo_seq), tracks)
    assert stats.mean_features_per_frame > 150
    assert acc.median_track_length >= 15
    assert acc.fraction_observations_off < 0.01
    assert acc.median_error_px < 0.3


def test_stereo_depth_matches_the_truth(sim_stereo_seq, frontend_run):
    from frontend.sim.oracle import SimulationOracle, stereo_depth_accuracy

    seq, tracks, stats = frontend_run
    rig = StereoRig.from_calibrations(seq.cameras[0], seq.cameras[1])
    acc = stereo_depth_accuracy(
        SimulationOracle(sim_stereo_seq), tracks, rig, band_m=(1.5, 4.5)
    )
    assert stats.mean_stereo_matches_per_frame > 100
    assert acc.num_near > 50
    assert acc.median_relative_error < 0.02 and acc.fraction_within_5pct > 0.85


def test_tracks_file_round_trip(tmp_path, frontend_run):
    _, tracks, _ = frontend_run
    tracks.save(tmp_path / "tracks.npz")
    back = Tracks.load(tmp_path / "tracks.npz")
    for name in (
        "frame_timestamps",
        "frame_idx",
        "track_id",
        "uv",
        "camera",
        "xy",
        "keyframe",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(tracks, name))


def test_tracks_file_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    """A write that fails half way (an object array np.load could not read back)
    leaves the previous tracks.npz as it was and no temporary file."""
    from frontend.files import npz_array, npz_file

    path = tmp_path / "tracks.npz"
    with npz_file(path) as zf:
        npz_array(zf, "frame_idx", np.arange(3))
    before = path.read_bytes()
    with pytest.raises(ValueError), npz_file(path) as zf:
        npz_array(zf, "frame_idx", np.arange(5))
        npz_array(zf, "uv", np.array([object()]))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["tracks.npz"]
    assert np.load(path)["frame_idx"].tolist() == [0, 1, 2]


def test_bad_images_are_counted_and_survived(sim_stereo_seq, tmp_path, caplog):
    root = tmp_path / "seq"
    shutil.copytree(sim_stereo_seq, root)
    frames = sorted((root / "mav0" / "cam0" / "data").glob("*.png"))
    cv2.imwrite(str(frames[10]), np.full((480, 640), 90, np.uint8))  # blank
    cv2.imwrite(str(frames[20]), np.full((480, 640), 255, np.uint8))  # saturated
    frames[30].write_bytes(b"garbage")  # unreadable
    frames[40].unlink()  # missing (still listed)
    csv = root / "mav0" / "cam0" / "data.csv"
    lines = csv.read_text().splitlines()
    lines[50], lines[51] = lines[51], lines[50]  # two rows out of order
    csv.write_text("\n".join(lines) + "\n")
    with caplog.at_level(logging.WARNING):
        seq = load_sequence(root)
        # every frame tracked: a skipped frame's file is never checked
        tracks, stats = run_frontend(FrontendConfig(skip=SkipConfig(max_in_row=0)), seq)
    assert any("out of order" in r.getMessage() for r in caplog.records)
    assert len(seq.images[0]) == len(frames) - 1
    assert stats.frame_status == {
        "ok": len(frames) - 4,
        "missing": 1,
        "blank": 1,
        "saturated": 1,
    }
    assert stats.num_resets == 3
    status = tracks.frame_status
    assert status is not None and status[10] == FrameStatus.BLANK
    assert not np.any(tracks.frame_idx == 10)
    assert stats.mean_features_per_frame > 150  # recovered after each reset


def test_track_cli(sim_stereo_seq, tmp_path):
    out = tmp_path / "tracks"
    result = run_cli(
        "track",
        str(sim_stereo_seq),
        "--out",
        str(out),
        "--set",
        "detector.max_features=120",
    )
    assert result.returncode == 0, result.stderr
    assert (out / "overlay.png").stat().st_size > 10_000
    tracks = Tracks.load(out / "tracks.npz")
    per_frame = np.bincount(tracks.frame_idx[tracks.cameras() == 0])
    assert per_frame.max() <= 120
    bad = run_cli(
        "track",
        str(sim_stereo_seq),
        "--out",
        str(tmp_path / "x"),
        "--set",
        "klt.windw_px=5",
    )
    assert bad.returncode == 2 and "windw_px" in bad.stderr


def test_real_euroc_feature_counts():
    seq = load_sequence(shared("euroc/V1_01_micro"))
    _, stats = run_frontend(FrontendConfig(), seq)
    assert stats.mean_features_per_frame >= 150
    assert stats.mean_stereo_matches_per_frame >= 100
    assert set(stats.frame_status) <= {"ok", "skipped"}  # no bad image
    assert sum(stats.frame_status.values()) == 95


def test_detection_tolerates_points_outside_the_image(rng):
    from frontend.tracking.detect import DetectorConfig, detect

    image = np.clip(make_texture(240, 320, rng), 0, 255).astype(np.uint8)
    existing = np.array([[-0.4, 10.0], [319.6, 239.9], [100.0, -0.2]])
    new = detect(DetectorConfig(max_features=50), image, existing, 20)
    assert 0 < len(new) <= 20


def test_detections_land_on_true_corners():
    """On a checkerboard (junctions known: every 48 px from 24.5) each junction but
    the one an existing feature holds gets exactly one detection, though more are
    wanted: Shi-Tomasi's other maxima of a blurred X-junction (diagonally off it,
    2.1 px measured, 4 px apart) fall to the minimum distance."""
    from frontend.tracking.detect import DetectorConfig, detect

    h, w, cell, first = 240, 336, 48, 24.5
    y, x = np.mgrid[0:h, 0:w]
    board = ((np.floor((x - 24.3) / cell) + np.floor((y - 24.3) / cell)) % 2) * 160
    image = cv2.GaussianBlur((board + 40).astype(np.uint8), (5, 5), 1.0)
    conf = DetectorConfig(max_features=96, grid_rows=4, grid_cols=6)
    existing = np.array([[first + 2 * cell, first + 2 * cell]])
    new = detect(conf, image, existing, 60)
    junction = np.round((new - first) / cell) * cell + first
    assert np.linalg.norm(new - junction, axis=1).max() < 3.0  # random: 1 % a point
    assert len(np.unique(junction, axis=0)) == len(new) == 7 * 5 - 1
    assert not np.any(np.all(junction == existing, axis=1))


def _keyframe_rows(tracks: Tracks) -> Tracks:
    rows = tracks.keyframe[tracks.frame_idx]
    return Tracks(
        tracks.frame_timestamps,
        tracks.frame_idx[rows],
        tracks.track_id[rows],
        tracks.uv[rows],
        tracks.cameras()[rows],
        tracks.xy[rows],
        tracks.keyframe,
        tracks.frame_status,
    )


def test_refinement_at_keyframes_only_keeps_keyframes_on_the_true_motion(
    sim_stereo_seq, frontend_run
):
    """`refine_every=0` refines at keyframes only (all the smoother sees), the
    default every 2nd frame: at keyframes the tracks stay as close to the truth as
    with refinement at every frame, and closer than with no refinement at all."""
    from frontend.sim.oracle import SimulationOracle, track_accuracy

    seq, default, _ = frontend_run
    oracle = SimulationOracle(sim_stereo_seq)
    runs = {
        "every": run_frontend(FrontendConfig(refine_every=1), seq)[0],
        "default": default,
        "keyframes": run_frontend(FrontendConfig(refine_every=0), seq)[0],
        "never": run_frontend(FrontendConfig(use_anchor_refinement=False), seq)[0],
    }
    acc = {k: track_accuracy(oracle, _keyframe_rows(v)) for k, v in runs.items()}
    # measured median (p99) at keyframes: every frame 0.080 (1.31) px, every 2nd
    # (the default) 0.080 (1.31) px, keyframes only 0.080 (1.25) px, never 0.30
    # (1.76) px
    for name in ("default", "keyframes"):
        assert acc[name].median_error_px < 0.25, name
        assert acc[name].p99_error_px < 3.7, name
        assert acc[name].median_error_px < 1.5 * acc["every"].median_error_px, name
    assert acc["never"].median_error_px > 0.2  # this test can see refinement missing


def test_frames_are_emitted_in_order_with_their_stereo_matches(
    sim_stereo_seq, tmp_path
):
    """Every frame reaches on_frame in order, with the right-image matches the table
    holds for it, also around a missing image (streaming consumers rely on both;
    a stereo matching run beside the next frame's tracking must keep them)."""
    seq = load_sequence(sim_stereo_seq)
    paths = list(seq.images[0].paths)
    paths[20] = tmp_path / "missing.png"
    left = replace(seq.images[0], paths=tuple(paths))
    seq = replace(seq, images=(left, *seq.images[1:]))
    frames = []
    conf = FrontendConfig(skip=SkipConfig(max_in_row=0))  # frame 20 is tracked
    tracks, stats = run_frontend(conf, seq, frames.append)
    assert [f.index for f in frames] == list(range(len(left)))
    assert frames[20].status == int(FrameStatus.MISSING) and stats.num_resets == 1
    right = tracks.cameras() == 1
    matched = 0
    for f in frames:
        rows = right & (tracks.frame_idx == f.index)
        by_id = dict(zip(tracks.track_id[rows].tolist(), tracks.xy[rows], strict=True))
        has = np.all(np.isfinite(f.xy_right), axis=1)
        assert set(f.ids[has].tolist()) == set(by_id)
        for tid, xy in zip(f.ids[has].tolist(), f.xy_right[has], strict=True):
            np.testing.assert_array_equal(xy, by_id[tid])
        matched += int(has.sum())
    assert matched > 100 * len(frames)  # the stereo matching did run


def test_composed_affines_follow_a_track_through_changing_affine_motion(rng):
    """Points moved frame after frame by a different affine each time (rotation,
    scale and shear: the anchor -> current affine a patch needs); composing the
    frame-to-frame neighbour affines gives the product of the true ones (analytic)
    within 1.5e-8, measured 3.2-4.8e-9 over three seeds (the fit's 1e-6
    regularization). The identity, a trivial answer, is 0.86 off."""
    from frontend.tracking.refine import compose_affines

    uv = rng.uniform([40, 40], [600, 440], (150, 2))
    affines = np.broadcast_to(np.eye(2), (150, 2, 2)).copy()
    truth = np.eye(2)
    for k in range(12):
        a = np.radians(3.0) * (1 + 0.1 * k)
        A = (
            (1 + 0.01 * (-1) ** k)
            * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            @ np.array([[1.0, 0.02], [0.0, 1.0]])
        )
        moved = (uv - [320, 240]) @ A.T + [320 + 2 * k, 240 - k]
        affines = compose_affines(affines, uv, moved)
        truth = A @ truth
        uv = moved
    np.testing.assert_allclose(
        affines, np.broadcast_to(truth, affines.shape), atol=1e-6
    )
    assert np.abs(truth - np.eye(2)).max() > 0.3
    few = compose_affines(np.eye(2)[None].repeat(5, 0), uv[:5], uv[:5] + 1.0)
    np.testing.assert_array_equal(few, np.eye(2)[None].repeat(5, 0))


def _patch_by_patch(images, anchors, uv_anchor, affines, cell):
    """Reference for the mosaic's cells: one cv2.warpAffine per patch."""
    half = cell // 2
    out = np.zeros((len(anchors), cell, cell), np.uint8)
    for i, (a, uv, A) in enumerate(zip(anchors, uv_anchor, affines, strict=True)):
        M = np.hstack([A, (half - A @ uv)[:, None]])
        out[i] = cv2.warpAffine(
            images[a], M, (cell, cell), flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )  # fmt: skip
    return out


def _cells(mosaic, n, cell):
    cols = mosaic.shape[1] // cell
    rows = -(-n // cols)
    grid = mosaic[: rows * cell, : cols * cell].reshape(rows, cell, cols, cell)
    return grid.transpose(0, 2, 1, 3).reshape(-1, cell, cell)[:n]


def test_atlas_mosaic_matches_one_warp_per_patch(rng):
    """Warped birth patches cut by one remap of the anchor-image atlas equal those of
    one warpAffine per patch (an independent OpenCV path), for 2500 patches (more
    than one remap call's 2184) of 24 textured 240 x 320 images, laid into a
    1280 x 720 mosaic, under rotations to 30 deg and scales 0.8-1.25, some hanging
    over the image's border: at most 1 grey level apart (fixed-point rounding), on
    under 1e-3 of the pixels (measured 2.6-3.0e-4 over three seeds). Images held
    apart (an atlas at its size limit) go patch by patch: identical. Unwarped
    patches, the trivial answer, are 7 grey levels off on average."""
    from frontend.tracking.refine import PATCH_PX, AnchorImages, _mosaic

    h, w = 240, 320
    images = {
        10 + k: np.clip(make_texture(h, w, rng), 0, 255).astype(np.uint8)
        for k in range(24)
    }
    n = 2500
    anchors = rng.choice(list(images), n)
    uv = rng.uniform([-4, -4], [w + 3, h + 3], (n, 2))
    ang = rng.uniform(-np.pi / 6, np.pi / 6, n)
    scale = rng.uniform(0.8, 1.25, n)
    c, s = np.cos(ang) * scale, np.sin(ang) * scale
    affines = np.stack([np.stack([c, -s], 1), np.stack([s, c], 1)], 1)
    affines[:, 0, 1] += rng.uniform(-0.1, 0.1, n)  # shear
    ref = _patch_by_patch(images, anchors, uv, affines, PATCH_PX)
    mosaic, centres = _mosaic(
        AnchorImages.of(images), anchors, uv, affines, (720, 1280)
    )
    got = _cells(mosaic, n, PATCH_PX)
    np.testing.assert_array_equal(
        centres[:3], [[PATCH_PX // 2 + k * PATCH_PX, PATCH_PX // 2] for k in range(3)]
    )
    diff = np.abs(got.astype(int) - ref)
    assert diff.max() <= 1
    assert (diff > 0).mean() < 1e-3

    class Tiny(AnchorImages):
        LIMIT_PX = 100  # no slot fits a 240 x 320 image

    apart = Tiny.of(images)
    assert not apart.slots and len(apart) == len(images)
    mosaic, _ = _mosaic(apart, anchors, uv, affines, (720, 1280))
    np.testing.assert_array_equal(_cells(mosaic, n, PATCH_PX), ref)
    unwarped = _patch_by_patch(
        images, anchors, uv, np.broadcast_to(np.eye(2), affines.shape), PATCH_PX
    )
    assert np.abs(unwarped.astype(int) - ref).mean() > 3


def test_atlas_reuses_freed_slots_and_keeps_images_when_it_grows(rng):
    """40 images (the atlas starts with 16 slots: it grows twice) read back
    bit-identical after growth; forgetting some frees their slots for the next ones
    (no growth), and a frame stored again replaces its image."""
    from frontend.tracking.refine import AnchorImages

    imgs = {k: rng.integers(0, 256, (48, 64), dtype=np.uint8) for k in range(40)}
    store = AnchorImages()
    for k, im in imgs.items():
        store[k] = im
    assert store.capacity == 64 and len(store) == 40
    for k, im in imgs.items():
        np.testing.assert_array_equal(store[k], im)
    keep = set(range(0, 40, 3))
    store.retain(keep)
    assert len(store) == len(keep) and 1 not in store and 3 in store
    for k in range(100, 150):
        store[k] = imgs[k % 40]
    assert store.capacity == 64
    store[3] = imgs[7]
    np.testing.assert_array_equal(store[3], imgs[7])
    for k in [*sorted(keep - {3}), *range(100, 150)]:
        np.testing.assert_array_equal(store[k], imgs[k % 40])
    with pytest.raises(ValueError):
        store[200] = np.zeros((10, 10), np.uint8)


def test_essential_check_flags_outliers_and_rejects_a_gyro_that_disagrees(rng):
    """Two views of 150 points 3-8 m away, 0.2 m and 4 deg apart, 0.3 px noise, 20
    correspondences replaced by random ones. With the true rotation as the gyro's,
    the test passes (the cheirality vote's rotation within 0.2 deg of the truth,
    measured 0.007-0.056 over six seeds) and flags at least 18 of the 20 outliers
    (measured 19-20) while keeping 95 % of the rest (measured all); with a
    gyro 10 deg off it is rejected and keeps every track (a wrong E must not drop
    good tracks). Keeping everything, the trivial answer, misses the outliers."""
    from frontend.geometry import exp_so3
    from frontend.tracking.outliers import OutlierConfig, reject_outliers

    f = 450.0
    n, bad = 150, 20
    X0 = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(3, 8, n)])
    R = exp_so3(
        np.radians(4.0) * np.array([0.3, 0.9, 0.2]) / np.linalg.norm([0.3, 0.9, 0.2])
    )
    t = np.array([0.15, 0.05, 0.12])
    X1 = X0 @ R.T + t
    xy0 = X0[:, :2] / X0[:, 2:]
    xy1 = X1[:, :2] / X1[:, 2:] + rng.normal(0, 0.3 / f, (n, 2))
    xy1[:bad] = rng.uniform(-0.6, 0.6, (bad, 2))
    res = reject_outliers(OutlierConfig(), xy0, xy1, f, R)
    assert res.status == "ok" and res.rotation_error_deg < 0.2
    assert (~res.inliers[:bad]).sum() >= 18
    assert res.inliers[bad:].mean() >= 0.95
    wrong = exp_so3(np.radians(10.0) * np.array([1.0, 0.0, 0.0])) @ R
    res = reject_outliers(OutlierConfig(), xy0, xy1, f, wrong)
    assert res.status == "rejected_gyro" and res.inliers.all()


def test_cheirality_vote_finds_the_true_rotation_also_on_short_baselines():
    """E of 60 two-view scenes (100 points 2-10 m away, rotations of ~0.1 rad,
    baselines of 1, 10 and 30 cm, 1 px noise): the rotation of the motion that puts
    the most inliers in front of both cameras is within 1.5 deg of the truth on
    every scene (measured 0.50). cv2.recoverPose, the previous way (an independent
    implementation, with a 50-unit distance cut), picks the 180 deg twin on 3 of
    the 1 cm scenes; the twin, a trivial wrong answer, is ~180 deg off."""
    from frontend.geometry import exp_so3, log_so3
    from frontend.tracking.outliers import _in_front

    worst, flipped = 0.0, 0
    for seed in range(60):
        rng = np.random.default_rng(seed)
        X0 = np.column_stack([rng.uniform(-3, 3, (100, 2)), rng.uniform(2, 10, 100)])
        R = exp_so3(rng.normal(0, 0.1, 3))
        t = rng.normal(0, 1, 3) * [0.01, 0.1, 0.3][seed % 3]
        X1 = X0 @ R.T + t
        xy0 = X0[:, :2] / X0[:, 2:]
        xy1 = X1[:, :2] / X1[:, 2:] + rng.normal(0, 1 / 450, (100, 2))
        E, mask = cv2.findEssentialMat(
            xy0, xy1, np.eye(3), method=cv2.USAC_ACCURATE, prob=0.999,
            threshold=1 / 450,
        )  # fmt: skip
        inl = mask.ravel().astype(bool)
        R1, R2, tt = cv2.decomposeEssentialMat(E)
        got = _in_front(xy0[inl], xy1[inl], (R1, R2), tt.ravel())
        worst = max(worst, np.degrees(np.linalg.norm(log_so3(got @ R.T))))
        _, Rr, _, _ = cv2.recoverPose(E, xy0, xy1, np.eye(3), mask=mask.copy())
        flipped += np.degrees(np.linalg.norm(log_so3(Rr @ R.T))) > 90
    assert worst < 1.5
    assert flipped >= 1


def test_slow_motion_skips_every_other_frame_and_keeps_the_tracks(
    sim_stereo_seq, frontend_run
):
    """On the tablet's hand-held motion (30 Hz) frames are skipped, never two in a
    row, untracked and out of the track table, yet reach on_frame (status `skipped`);
    at keyframes the tracks stay as close to the renderer's truth as when every
    frame is tracked (measured: 42 of 90 skipped; median 0.080 against 0.079 px,
    p99 1.31 against 1.23 px; 10 keyframes both)."""
    from frontend.sim.oracle import SimulationOracle, track_accuracy

    seq, _, _ = frontend_run
    frames = []
    tracks, stats = run_frontend(FrontendConfig(), seq, frames.append)
    every, _ = run_frontend(FrontendConfig(skip=SkipConfig(max_in_row=0)), seq)
    n = len(seq.images[0])
    assert [f.index for f in frames] == list(range(n))
    skipped = np.array([f.status == int(FrameStatus.SKIPPED) for f in frames])
    assert skipped.sum() > n // 4
    assert not np.any(skipped[1:] & skipped[:-1])  # max_in_row=1
    assert stats.frame_status == {"ok": n - skipped.sum(), "skipped": skipped.sum()}
    assert not np.isin(tracks.frame_idx, np.flatnonzero(skipped)).any()
    assert all(len(f.ids) == 0 for f in np.array(frames, object)[skipped])
    oracle = SimulationOracle(sim_stereo_seq)
    acc = track_accuracy(oracle, _keyframe_rows(tracks))
    acc_every = track_accuracy(oracle, _keyframe_rows(every))
    assert acc.median_error_px < 0.25
    assert acc.p99_error_px < 3.7
    assert acc.median_error_px < 1.5 * acc_every.median_error_px


def test_flow_prediction_starts_klt_where_it_finds_the_tracks(sim_stereo_seq):
    """With `use_flow_prediction` (off by default) each track's last unpredicted image
    motion (the translation's flow), added to the gyro's rotation, puts KLT's start
    closer to where KLT then finds the track, and the tracks stay as close to the
    renderer's truth. Measured (every frame
    tracked): median start error 0.24 px against 1.02 px with the rotation alone;
    median error against the truth 0.075 px both, p99 1.39 px both."""
    from frontend.sim.oracle import SimulationOracle, track_accuracy

    seq = load_sequence(sim_stereo_seq)
    every = SkipConfig(max_in_row=0)
    tracks, stats = run_frontend(
        FrontendConfig(skip=every, use_flow_prediction=True), seq
    )
    rotation_only, base = run_frontend(FrontendConfig(skip=every), seq)
    assert base.prediction_error_px > 0.5  # the translation's flow is there to see
    assert stats.prediction_error_px < 0.7 * base.prediction_error_px
    assert stats.prediction_error_px < 0.75
    oracle = SimulationOracle(sim_stereo_seq)
    acc = track_accuracy(oracle, tracks)
    acc_base = track_accuracy(oracle, rotation_only)
    assert acc.median_error_px < 0.2
    assert acc.median_error_px < 1.2 * acc_base.median_error_px
    assert acc.p99_error_px < 1.5 * acc_base.p99_error_px


def test_fast_motion_tracks_every_frame(tmp_path):
    """The same hand-held motion five times faster (0.25-1.75 Hz components): the
    flow the gyro does not predict and the rotation per frame exceed the skip
    limits, so frames are not skipped (a fixed half rate broke tracking on such
    motion). Measured: 2 of 60 skipped (in the still start), 23 with the flow and
    rotation limits off."""
    out = tmp_path / "fast"
    result = run_cli(
        "simulate", str(out), "--preset", "tablet", "--seed", "2",
        "--set", "duration_s=2.0",
        "--set", "motion.handheld.frequency_range_hz=[0.25, 1.75]",
        "--set", "motion.handheld.static_start_s=0.1",
        "--set", "motion.handheld.ramp_s=0.2",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    seq = load_sequence(out)
    _, stats = run_frontend(FrontendConfig(), seq)
    skipped = stats.frame_status.get("skipped", 0)
    assert skipped <= 6, stats.frame_status


def test_right_images_read_ahead_match_at_keyframes_and_survive_bad_files(
    sim_stereo_seq, tmp_path, caplog
):
    """With stereo at keyframes only, right images are read ahead for the frames
    likely to be keyframes: every keyframe still gets its matches, no other frame
    does, and an unreadable right image at a keyframe costs that keyframe's matches
    only (a warning, the left tracks unchanged)."""
    from frontend.tracking.stereo import StereoConfig

    conf = FrontendConfig(stereo=StereoConfig(keyframes_only=True))
    seq = load_sequence(sim_stereo_seq)

    def right_rows(tracks):
        cam1 = tracks.cameras() == 1
        return {int(f): int(n) for f, n in zip(*np.unique(
            tracks.frame_idx[cam1], return_counts=True), strict=True)}  # fmt: skip

    clean, _ = run_frontend(conf, seq)
    keyframes = np.flatnonzero(clean.keyframe)
    assert set(right_rows(clean)) == set(keyframes.tolist())
    assert min(right_rows(clean).values()) > 50
    bad = [int(k) for k in keyframes[[3, 6, 9]]]
    paths = list(seq.images[1].paths)
    for k in bad:
        paths[k] = tmp_path / f"missing_{k}.png"
    right = replace(seq.images[1], paths=tuple(paths))
    broken = replace(seq, images=(seq.images[0], right))
    with caplog.at_level(logging.WARNING):
        tracks, stats = run_frontend(conf, broken)
    assert set(right_rows(tracks)) == set(keyframes.tolist()) - set(bad)
    assert stats.num_resets == 0
    warned = [r.getMessage() for r in caplog.records if "cam1 frame" in r.getMessage()]
    assert sorted(int(m.split()[2].rstrip(":")) for m in warned) == bad
    left, left_clean = tracks.cameras() == 0, clean.cameras() == 0
    np.testing.assert_array_equal(tracks.xy[left], clean.xy[left_clean])
