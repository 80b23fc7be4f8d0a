"""Landmark creation in a stereo window: a track becomes a landmark at its second
keyframe, placed from its first stereo pair, and the new view is gated."""

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L

from backend.vio.landmarks import Landmarks, VisionConfig
from backend.vio.observations import KeyframeObservations
from frontend.types import CameraCalibration, CameraModel


def _rig() -> tuple[CameraCalibration, CameraCalibration]:
    model = CameraModel(640, 480, np.array([[400.0, 0, 320], [0, 400, 240], [0, 0, 1]]))
    right = np.eye(4)
    right[0, 3] = 0.11  # 11 cm baseline along cam x
    return (
        CameraCalibration("cam0", model, np.eye(4), 20.0),
        CameraCalibration("cam1", model, right, 20.0),
    )


def _seen(cams, T: np.ndarray, points: np.ndarray) -> KeyframeObservations:
    """Exact normalized observations of world points from body pose T."""
    xy = []
    for cam in cams:
        cam_from_world = np.linalg.inv(T @ cam.body_from_cam)
        pc = points @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
        xy.append(pc[:, :2] / pc[:, 2:])
    return KeyframeObservations(np.arange(len(points)), xy[0], xy[1])


class _Window:
    """Landmarks with a window of keyframe poses (10 Hz keyframes): `observe` takes
    the landmarks' arguments without the window view."""

    def __init__(self, conf: VisionConfig, poses: list[np.ndarray]):
        self.marks = Landmarks(conf, _rig())
        self.poses = poses

    def time(self, k: int) -> float:
        return 0.1 * k

    def image_pose(self, k: int) -> np.ndarray:
        return self.poses[k]

    def observe(self, *args):
        return self.marks.observe(*args, self)

    def __getattr__(self, name):
        return getattr(self.marks, name)


def _window(conf: VisionConfig, poses: list[np.ndarray]) -> _Window:
    return _Window(conf, poses)


def test_stereo_landmark_waits_for_its_second_keyframe(rng):
    cams = _rig()
    points = rng.uniform([-1, -1, 3], [1, 1, 6], (20, 3))
    T0, T1 = np.eye(4), np.eye(4)
    T1[:3, 3] = [0.05, 0.0, 0.02]
    poses = [T0, T1]
    marks = _window(VisionConfig(), poses)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    counts = marks.observe(
        0, 0.0, T0, _seen(cams, T0, points), -1, 5.0, graph, values, {}
    )
    # one keyframe's pair constrains no pose: nothing enters the graph yet
    assert counts.factors == 0 and graph.size() == 0 and values.size() == 0
    counts = marks.observe(
        1, 0.1, T1, _seen(cams, T1, points), -1, 5.0, graph, values, {}
    )
    assert len(marks.active) == 20 and counts.known == 20 and counts.rejected == 0
    assert counts.factors == 4 * 20  # both views of both keyframes
    for tid, j in marks.active.items():
        np.testing.assert_allclose(values.atPoint3(L(j)), points[tid], atol=1e-9)
    # the old behaviour, for contrast: landmarks at once, two factors each
    now = _window(VisionConfig(stereo_min_keyframes=1), poses)
    g = gtsam.NonlinearFactorGraph()
    c = now.observe(0, 0.0, T0, _seen(cams, T0, points), -1, 5.0, g, gtsam.Values(), {})
    assert c.factors == 2 * 20 and len(now.active) == 20


def test_second_view_that_disagrees_is_gated_and_starts_again(rng):
    cams = _rig()
    points = rng.uniform([-1, -1, 3], [1, 1, 6], (20, 3))
    T0, T1 = np.eye(4), np.eye(4)
    T1[:3, 3] = [0.05, 0.0, 0.02]
    marks = _window(VisionConfig(), [T0, T1, T1])
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    marks.observe(0, 0.0, T0, _seen(cams, T0, points), -1, 5.0, graph, values, {})
    wrong = T1.copy()
    wrong[:3, 3] += [0.3, 0, 0]  # a prediction 30 cm off: ~25-40 px at 3-6 m
    counts = marks.observe(
        1, 0.1, wrong, _seen(cams, T1, points), -1, 5.0, graph, values, {}
    )
    assert counts.known == 20 and counts.rejected == 20 and counts.factors == 0
    assert not marks.active and len(marks.stereo_first) == 20  # the new pair is first
    counts = marks.observe(
        2, 0.2, T1, _seen(cams, T1, points), -1, 5.0, graph, values, {}
    )
    assert len(marks.active) == 20 and counts.rejected == 0


def _right_factors(graph, cams, poses, points, active) -> int:
    """Projection factors whose measurement is cam1's pixel of their point (found
    by projecting it into both cameras at its keyframe's pose)."""
    from gtsam import Symbol

    point_of = {j: points[tid] for tid, j in active.items()}
    n = 0
    for i in range(graph.size()):
        f = graph.at(i)
        if not isinstance(f, gtsam.GenericProjectionFactorCal3_S2):
            continue
        x, lm = (Symbol(key).index() for key in f.keys())  # noqa: SIM118 (a method)
        pixels = []
        for cam in cams:
            cam_from_world = np.linalg.inv(poses[x] @ cam.body_from_cam)
            pc = cam_from_world[:3, :3] @ point_of[lm] + cam_from_world[:3, 3]
            pixels.append(cam.model.K[:2, :2] @ (pc[:2] / pc[2]) + cam.model.K[:2, 2])
        d0, d1 = (np.linalg.norm(f.measured() - p) for p in pixels)
        assert min(d0, d1) < 1e-6
        n += d1 < d0
    return n


def test_known_landmarks_are_gated_and_their_cam1_views_capped(rng):
    """Four keyframes of 20 stereo points: landmarks at the second, then every
    known point seen again adds a cam0 factor and, by default, a cam1 factor;
    with `max_right_views=2` the cam1 factors stop after the two of the first pair
    and the second keyframe (counted on the factors' body_P_sensor). Points moved
    by 30 cm are refused by the gate, all of them (and the trivial answer, no
    gate, would add 20 cam0 factors)."""
    cams = _rig()
    points = rng.uniform([-1, -1, 3], [1, 1, 6], (20, 3))
    poses = [np.eye(4) for _ in range(5)]
    for k, T in enumerate(poses):
        T[:3, 3] = [0.05 * k, 0.0, 0.02 * k]
    counts = {}
    for limit in (0, 2):
        marks = _window(VisionConfig(max_right_views=limit), poses)
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        for k in range(4):
            c = marks.observe(
                k, 0.1 * k, poses[k], _seen(cams, poses[k], points), -1, 5.0,
                graph, values, {},
            )  # fmt: skip
            assert c.rejected == 0
        counts[limit] = _right_factors(graph, cams, poses, points, marks.active)
        assert c.known == 20 and len(marks.active) == 20
    assert counts == {0: 20 * 4, 2: 20 * 2}
    moved = points + [0.3, 0.0, 0.0]
    c = marks.observe(
        4, 0.4, poses[4], _seen(cams, poses[4], moved), -1, 5.0, graph, values, {}
    )
    assert c.known == 20 and c.rejected == 20 and c.factors == 0
