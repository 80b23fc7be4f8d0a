"""A bag's own calibration: `sensor_msgs/CameraInfo` for each camera's intrinsics and
`/tf_static` for where it sits on the IMU, used by `mobivio import BAG` when no
Kalibr camchain is given.

ROS conventions followed (sensor_msgs/msg/CameraInfo.msg, REP 103/105):
- `K` (row-major 3x3) and `D` describe the *raw* image; `distortion_model` is
  `plumb_bob` (k1 k2 t1 t2 k3), `rational_polynomial` (k1 k2 t1 t2 k3 k4 k5 k6) or
  `equidistant` (k1 k2 k3 k4, the fisheye model of ROS's camera_calibration); an
  all-zero or empty `D` is no distortion. mobivio keeps four coefficients
  (radial-tangential k1 k2 p1 p2, or equidistant), so a non-zero k3..k6 is refused.
- A rectified topic (`image_rect*`) is undistorted: its camera is the projection
  `P`'s 3x3 part with no distortion.
- The message's `header.frame_id` is the camera's optical frame (z forward, x right,
  y down: mobivio's camera frame). `/tf_static` holds `geometry_msgs/TransformStamped`
  whose transform is the pose of `child_frame_id` in `header.frame_id`; the chain
  from the IMU message's `frame_id` to the camera's frame gives EuRoC's T_BS.
ROS 1 bags spell the matrices `K`, `D`, `P`; ROS 2 bags `k`, `d`, `p`: both are read.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError
from ..geometry import make_pose, matrix_from_quat_wxyz
from ..types import CameraCalibration, CameraModel, DistortionModel
from .rosbag import messages

CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF = "tf2_msgs/msg/TFMessage"
TF_STATIC_TOPIC = "/tf_static"


def info_topic_for(image_topic: str) -> str:
    """The CameraInfo topic image_transport pairs with `image_topic`: the sibling
    `camera_info` in the same namespace (`/cam0/image_raw` -> `/cam0/camera_info`)."""
    namespace = image_topic.rsplit("/", 1)[0]
    return f"{namespace}/camera_info"


def _field(msg: Any, name: str) -> np.ndarray:
    value = getattr(msg, name, None)
    if value is None:
        value = getattr(msg, name.lower())
    return np.asarray(value, dtype=float).ravel()


def camera_model_from_info(msg: Any, image_topic: str, where: str) -> CameraModel:
    """The CameraModel a `sensor_msgs/CameraInfo` states for `image_topic`."""
    width, height = int(msg.width), int(msg.height)
    if width <= 0 or height <= 0:
        raise InputError(
            f"{where}: CameraInfo states a {width}x{height} image (not calibrated);"
            " pass --calib CAMCHAIN_YAML"
        )
    rectified = "image_rect" in image_topic.rsplit("/", 1)[-1]
    if rectified:
        P = _field(msg, "P").reshape(3, 4)
        K = P[:, :3].copy()
    else:
        K = _field(msg, "K").reshape(3, 3)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(
            f"{where}: CameraInfo focal lengths {K[0, 0]}, {K[1, 1]} (an uncalibrated"
            " camera publishes zeros); pass --calib CAMCHAIN_YAML"
        )
    D = _field(msg, "D")
    name = str(msg.distortion_model).strip().lower()
    if rectified or not D.size or not np.any(D):
        return CameraModel(width, height, K)
    if name in ("plumb_bob", "rational_polynomial"):
        if np.any(D[4:]):
            raise InputError(
                f"{where}: {name} distortion with k3..k6 = {D[4:].tolist()}: mobivio"
                " keeps k1 k2 p1 p2 only; recalibrate with 4 coefficients (Kalibr"
                " radtan) and pass --calib CAMCHAIN_YAML"
            )
        model = DistortionModel.RADTAN
    elif name in ("equidistant", "fisheye", "kannala_brandt"):
        model = DistortionModel.EQUIDISTANT
    else:
        raise InputError(
            f"{where}: CameraInfo distortion_model {msg.distortion_model!r} is not"
            " plumb_bob, rational_polynomial or equidistant; pass --calib CAMCHAIN_YAML"
        )
    coeffs = np.zeros(4)
    coeffs[: min(4, D.size)] = D[:4]
    return CameraModel(width, height, K, model, coeffs)


@dataclass
class StaticTransforms:
    """The rigid transforms of `/tf_static`, as a graph of frames."""

    edges: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    """frame -> neighbour -> frame_from_neighbour (4x4)."""

    def add(self, msg: Any) -> None:
        """Every `TransformStamped` of one `tf2_msgs/TFMessage`."""
        for t in msg.transforms:
            parent = str(t.header.frame_id).lstrip("/")
            child = str(t.child_frame_id).lstrip("/")
            tr, q = t.transform.translation, t.transform.rotation
            R = matrix_from_quat_wxyz(np.array([q.w, q.x, q.y, q.z], dtype=float))
            parent_from_child = make_pose(R, np.array([tr.x, tr.y, tr.z], dtype=float))
            self.edges.setdefault(parent, {})[child] = parent_from_child
            self.edges.setdefault(child, {})[parent] = np.linalg.inv(parent_from_child)

    def lookup(self, target: str, source: str) -> np.ndarray | None:
        """target_from_source through the graph (breadth first), or None when no
        chain of static transforms links them."""
        target, source = target.lstrip("/"), source.lstrip("/")
        if target == source:
            return np.eye(4)
        seen = {target: np.eye(4)}  # frame -> target_from_frame
        queue = deque([target])
        while queue:
            frame = queue.popleft()
            for neighbour, frame_from_neighbour in self.edges.get(frame, {}).items():
                if neighbour not in seen:
                    seen[neighbour] = seen[frame] @ frame_from_neighbour
                    if neighbour == source:
                        return seen[neighbour]
                    queue.append(neighbour)
        return None

    @property
    def frames(self) -> list[str]:
        return sorted(self.edges)


def bag_cameras(
    reader: Any, image_topics: tuple[str, ...], imu_topic: str, where: Any
) -> tuple[CameraCalibration, ...]:
    """cam0, cam1, ... of `image_topics` from their CameraInfo (the first message of
    each) and `/tf_static`, in the frame of `imu_topic`'s messages (the body)."""

    def first(topic: str) -> Any:
        for m in messages(reader, [topic], where):
            return m.msg
        raise InputError(f"{where}: topic {topic} has no messages")

    imu_frame = str(first(imu_topic).header.frame_id).lstrip("/")
    tf = StaticTransforms()
    if TF_STATIC_TOPIC in reader.topics:
        for m in messages(reader, [TF_STATIC_TOPIC], where):
            tf.add(m.msg)
    cameras = []
    for i, topic in enumerate(image_topics):
        info_topic = info_topic_for(topic)
        info = first(info_topic)
        here = f"{where}: {info_topic}"
        model = camera_model_from_info(info, topic, here)
        cam_frame = str(info.header.frame_id).lstrip("/")
        body_from_cam = tf.lookup(imu_frame, cam_frame)
        if body_from_cam is None:
            raise InputError(
                f"{here}: no {TF_STATIC_TOPIC} transform links the camera frame"
                f" {cam_frame!r} to the IMU frame {imu_frame!r} (frames:"
                f" {', '.join(tf.frames) or 'none'}); pass --calib CAMCHAIN_YAML"
            )
        cameras.append(CameraCalibration(f"cam{i}", model, body_from_cam, 0.0))
    return tuple(cameras)
