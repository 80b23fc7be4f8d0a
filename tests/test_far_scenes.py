"""Far-scene presets (issue 40 item 3): the coast scene puts every trackable corner
20-500 m from the camera, its sky and water hold no corners, its surf moves, and the
outdoor motions have the character their presets state. Rendered tiny (160x120)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from backend.resources import device_path
from backend.stages import simulator_config
from frontend.camera import pixel_grid, unproject
from frontend.datasets.device import load_device
from frontend.sim.simulate import Simulation, _render_one, scene_renderer, simulate
from frontend.tracking.detect import DetectorConfig, detect

FAR = ["drone_cruise", "walk_facade", "pan", "tripod_turn", "hover"]
TINY = [
    "camera.width=160",
    "camera.height=120",
    "camera.intrinsics=[130.0,130.0,79.5,59.5]",
    "coast.focal_px=130.0",
]


def _sim(preset: str, extra: list[str] | None = None):
    overrides = [*(TINY if preset != "tablet" else TINY[:3]), *(extra or [])]
    conf = simulator_config(preset, None, overrides, 3)
    return conf, simulate(conf, load_device(device_path(conf.imu.device)))


def _world_from_cam(sim: Simulation) -> np.ndarray:
    state = sim.motion.state(sim.frame_t)
    return state.world_from_body @ sim.cameras[0].body_from_cam


def _frames(preset: str, which=(0.2, 0.5, 0.9)):
    """(image uint8, ray depth (H, W), world_from_cam, camera, noise-free image) at
    fractions of the run, rendered as the simulator writes them (shutter, blur,
    noise)."""
    conf, sim = _sim(preset)
    renderer = scene_renderer(conf, sim.ground_truth)
    poses = _world_from_cam(sim)
    cam = sim.cameras[0]
    out = []
    for f in which:
        j = int(f * (len(sim.frame_t) - 1))
        intensity = _render_one(renderer, conf, sim, cam, j, poses[j])
        noisy = intensity + np.random.default_rng(j).normal(0, 2.0, intensity.shape)
        image = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        depth = renderer.render(cam.model, poses[j], float(sim.frame_t[j]))[1]
        clean = np.clip(np.rint(intensity), 0, 255).astype(np.uint8)
        out.append((image, depth, poses[j], cam, clean))
    return out


def _corners(image: np.ndarray, quality: float = 0.01) -> np.ndarray:
    """Shi-Tomasi corners through the pipeline's detector (grid, spacing), at
    OpenCV's usual quality 0.01. The pipeline's own 0.001 also takes sensor-noise
    corners in the sky of noisy images (measured: 20-25 % of its corners on
    tripod_turn and walk_facade), a frontend matter, not the scene's."""
    conf = DetectorConfig(min_distance_px=6.0, border_px=4, quality_level=quality)
    return detect(conf, image, np.empty((0, 2)), 200)


@pytest.mark.parametrize("preset", FAR)
def test_far_presets_put_corners_20_to_500_m_away(preset):
    """Every detected corner's depth (the nearest ray distance of the rendered frame
    within 2 px: a corner on a silhouette against the sky sits on its edge) is
    20-500 m. Measured on seed 3: 34-370 m on walk_facade, 40-300 m on pan and
    tripod_turn, 72-410 m on drone_cruise and hover."""
    depths = []
    for image, depth, *_ in _frames(preset):
        uv = np.rint(_corners(image)).astype(int)
        assert len(uv) >= 30, f"{preset}: only {len(uv)} corners"
        nearest = cv2.erode(np.where(np.isfinite(depth), depth, 1e9), np.ones((5, 5)))
        depths.append(nearest[uv[:, 1], uv[:, 0]])
    d = np.concatenate(depths)
    assert np.all(d < 1e9), "a corner in the sky"
    assert d.min() >= 20.0 and d.max() <= 500.0, (d.min(), d.max())


def test_the_room_is_not_far():
    """The same measure on the room preset: corners 0.5-6 m away (fails the far
    bound, so the test above can fail)."""
    conf, sim = _sim("tablet", ["camera.distortion_coeffs=[0,0,0,0]"])
    renderer = scene_renderer(conf, sim.ground_truth)
    pose = _world_from_cam(sim)[len(sim.frame_t) // 2]
    image, depth = renderer.render(sim.cameras[0].model, pose)
    uv = np.rint(_corners(np.clip(image, 0, 255).astype(np.uint8))).astype(int)
    assert np.median(depth[uv[:, 1], uv[:, 0]]) < 10.0


@pytest.mark.parametrize("preset", ["drone_cruise", "tripod_turn"])
def test_sky_and_water_hold_no_corners(preset):
    """No corner inside the sky (rays that hit nothing) or the water (hits on z = 0
    outside the surf band), 5 px in from their edges: neither Shi-Tomasi (quality
    0.01) nor FAST (threshold 20) on the noisy image, nor the pipeline's detector
    (quality 0.001) on the noise-free one. Both regions cover a large part of the
    image (measured 9-40 % after the erosion), so the check is not vacuous."""
    fast = cv2.FastFeatureDetector_create(20)
    for image, depth, pose, cam, clean in _frames(preset):
        rays = unproject(cam.model, pixel_grid(cam.model)) @ pose[:3, :3].T
        hit = pose[:3, 3] + rays * np.where(np.isfinite(depth), depth, 0).reshape(-1, 1)
        water = (np.abs(hit[:, 2]) < 1e-3) & (hit[:, 1] < -13.0)
        blank = (~np.isfinite(depth.ravel())) | water
        blank = blank.reshape(depth.shape).astype(np.uint8)
        inner = cv2.erode(blank, np.ones((11, 11), np.uint8)).astype(bool)
        assert inner.mean() > 0.05, inner.mean()
        found = [
            _corners(image),
            np.array([k.pt for k in fast.detect(image)]).reshape(-1, 2),
            _corners(clean, quality=0.001),
        ]
        assert min(len(c) for c in found) >= 30
        for corners in found:
            uv = np.rint(corners).astype(int)
            assert not inner[uv[:, 1], uv[:, 0]].any()


def test_surf_moves_and_the_cliff_does_not():
    """Same camera pose, 1 s apart: surf pixels change (the foam moved 1.5 m),
    cliff pixels are identical."""
    conf, sim = _sim("drone_cruise")
    renderer = scene_renderer(conf, sim.ground_truth)
    cam = sim.cameras[0]
    pose = _world_from_cam(sim)[0]
    a, depth = renderer.render(cam.model, pose, 1.0)
    b, _ = renderer.render(cam.model, pose, 2.0)
    rays = unproject(cam.model, pixel_grid(cam.model)) @ pose[:3, :3].T
    hit = pose[:3, 3] + rays * np.where(np.isfinite(depth), depth, 0).reshape(-1, 1)
    surf = (np.abs(hit[:, 2]) < 1e-3) & (hit[:, 1] > -11.0)
    cliff = (np.abs(hit[:, 1]) < 1e-3).reshape(depth.shape).astype(np.uint8)
    cliff = cv2.erode(cliff, np.ones((5, 5), np.uint8)).ravel().astype(bool)
    assert surf.sum() > 50 and cliff.sum() > 1000
    diff = np.abs(a - b).ravel()
    assert np.mean(diff[surf]) > 10.0  # grey levels
    assert np.max(diff[cliff]) == 0.0


def _yaw_deg(world_from_cam: np.ndarray) -> np.ndarray:
    forward = world_from_cam[:, :3, 2]
    return np.degrees(np.unwrap(np.arctan2(-forward[:, 0], forward[:, 1])))


def test_tripod_turn_rotates_about_a_fixed_camera_centre():
    """The camera centre stays within 1 mm (measured 1e-9 m) while the camera turns
    by more than 60 deg (preset: 70 deg out and back); the IMU, 5 cm off, moves."""
    _, sim = _sim("tripod_turn")
    poses = _world_from_cam(sim)
    centre = poses[:, :3, 3]
    assert np.max(np.linalg.norm(centre - centre[0], axis=1)) < 1e-3
    yaw = _yaw_deg(poses)
    assert yaw.max() - yaw.min() > 60.0
    body = sim.ground_truth.positions
    assert np.ptp(body, axis=0).max() > 0.02


def test_drone_cruise_speed_turns_and_gimbal():
    """After its 2 s ramp, the drone flies 4-8 m/s (preset: 6 m/s +-30 %), its speed
    changes by more than 2 m/s and its heading by more than 15 deg; the gimbal keeps
    the camera level (roll under 0.5 deg)."""
    _, sim = _sim("drone_cruise")
    t = sim.frame_t
    poses = _world_from_cam(sim)
    v = np.gradient(poses[:, :3, 3], t, axis=0)
    speed = np.linalg.norm(v, axis=1)[t > 2.5]
    assert speed.min() >= 4.0 and speed.max() <= 8.0, (speed.min(), speed.max())
    assert np.ptp(speed) > 2.0
    heading = np.degrees(np.arctan2(v[t > 2.5, 1], v[t > 2.5, 0]))
    assert np.ptp(heading) > 15.0
    right = poses[:, :3, 0]  # the camera's x axis stays horizontal
    assert np.degrees(np.max(np.abs(np.arcsin(right[:, 2])))) < 0.5


def test_pan_and_hover_are_rotation_dominant():
    """Pan: more than 80 deg of yaw swing with under 0.8 m of camera travel; hover:
    the camera stays within 0.3 m of where it started while yawing > 20 deg."""
    _, pan = _sim("pan")
    poses = _world_from_cam(pan)
    assert np.ptp(_yaw_deg(poses)) > 80.0
    assert np.ptp(poses[:, :3, 3], axis=0).max() < 0.8
    _, hover = _sim("hover", ["duration_s=20"])
    poses = _world_from_cam(hover)
    assert np.max(np.linalg.norm(poses[:, :3, 3] - poses[0, :3, 3], axis=1)) < 0.3
    assert np.ptp(_yaw_deg(poses)) > 20.0
