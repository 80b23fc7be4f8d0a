"""Write ROS bags without ROS (`rosbags`): a sequence as ROS 1 `.bag` or a ROS 2 bag
folder (sqlite3 or mcap), for other VIOs' ROS front ends, and for the import tests
and benchmark. Messages: `sensor_msgs/Imu`, `sensor_msgs/Image` (mono8 or mono16;
bgr8 for colour), `sensor_msgs/CompressedImage` (png), `geometry_msgs/PoseStamped`.
Header stamps and log times are the sensor stamps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..geometry import quat_wxyz_from_matrix
from ..types import CameraCalibration, DistortionModel, Sequence

STORAGES = ("ros1", "sqlite3", "mcap")


class BagWriter:
    """One bag being written; use as a context manager."""

    def __init__(self, path: Path, storage: str):
        from rosbags.typesys import Stores, get_typestore

        if storage not in STORAGES:
            raise ValueError(f"storage {storage!r} is not one of {STORAGES}")
        self.ros1 = storage == "ros1"
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.ROS2_HUMBLE)
        if self.ros1:
            from rosbags.rosbag1 import Writer as Writer1

            self.writer: Any = Writer1(Path(path))
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer2(Path(path), version=9, storage_plugin=plugin)
        if "tf2_msgs/msg/TFMessage" not in self.ts.types:  # ROS 1 noetic's store
            from rosbags.typesys import get_types_from_msg

            tf_msg = "geometry_msgs/TransformStamped[] transforms"
            self.ts.register(get_types_from_msg(tf_msg, "tf2_msgs/msg/TFMessage"))
        self.conns: dict[str, Any] = {}
        self.seq = 0

    def __enter__(self) -> BagWriter:
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def _type(self, name: str) -> Any:
        return self.ts.types[name]

    def _write(
        self, topic: str, msgtype: str, ns: int, msg: Any, log_ns: int | None = None
    ) -> None:
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(
                topic, msgtype, typestore=self.ts
            )
        if self.ros1:
            data = self.ts.serialize_ros1(msg, msgtype)
        else:
            data = self.ts.serialize_cdr(msg, msgtype)
        self.writer.write(
            self.conns[topic], int(ns if log_ns is None else log_ns), data
        )

    def _header(self, ns: int, frame: str) -> Any:
        stamp = self._type("builtin_interfaces/msg/Time")(
            sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000
        )
        header = self._type("std_msgs/msg/Header")
        self.seq += 1
        if self.ros1:
            return header(seq=self.seq, stamp=stamp, frame_id=frame)
        return header(stamp=stamp, frame_id=frame)

    def _vec(self, v: np.ndarray) -> Any:
        x, y, z = (float(c) for c in v)
        return self._type("geometry_msgs/msg/Vector3")(x=x, y=y, z=z)

    def imu(
        self,
        topic: str,
        ns: int,
        gyro: np.ndarray,
        accel: np.ndarray,
        log_ns: int | None = None,
    ) -> None:
        """One IMU sample (rad/s, m/s^2) stamped `ns` (recorded at `log_ns`, default
        `ns`); orientation marked unknown (covariance[0] = -1)."""
        quat = self._type("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0)
        unknown = np.zeros(9)
        unknown[0] = -1.0
        msgtype = "sensor_msgs/msg/Imu"
        msg = self._type(msgtype)(
            header=self._header(ns, "imu"),
            orientation=quat,
            orientation_covariance=unknown,
            angular_velocity=self._vec(gyro),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=self._vec(accel),
            linear_acceleration_covariance=np.zeros(9),
        )
        self._write(topic, msgtype, ns, msg, log_ns)

    def image(
        self,
        topic: str,
        ns: int,
        image: np.ndarray,
        compressed: bool = False,
        frame: str = "cam",
    ) -> None:
        """A grayscale (uint8: mono8, uint16: mono16) or BGR (bgr8) image."""
        if compressed:
            import cv2

            ok, png = cv2.imencode(".png", image)
            assert ok
            msgtype = "sensor_msgs/msg/CompressedImage"
            msg = self._type(msgtype)(
                header=self._header(ns, frame), format="png", data=png.ravel()
            )
            self._write(topic, msgtype, ns, msg)
            return
        h, w = image.shape[:2]
        if image.ndim == 3:
            encoding = "bgr8"
        else:
            encoding = "mono16" if image.dtype == np.uint16 else "mono8"
        data = np.ascontiguousarray(image).view(np.uint8).ravel()
        msgtype = "sensor_msgs/msg/Image"
        msg = self._type(msgtype)(
            header=self._header(ns, frame),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,  # numpy's native order on every platform mobivio runs on
            step=data.size // h,
            data=data,
        )
        self._write(topic, msgtype, ns, msg)

    def camera_info(self, topic: str, ns: int, cam: CameraCalibration) -> None:
        """A `sensor_msgs/CameraInfo` of `cam`'s intrinsics (frame `cam.name`)."""
        m = cam.model
        model = {
            DistortionModel.NONE: "plumb_bob",
            DistortionModel.RADTAN: "plumb_bob",
            DistortionModel.EQUIDISTANT: "equidistant",
        }[m.distortion_model]
        coeffs = list(m.distortion_coeffs) + ([0.0] if model == "plumb_bob" else [])
        P = np.hstack([m.K, np.zeros((3, 1))])
        msgtype = "sensor_msgs/msg/CameraInfo"
        names = ("D", "K", "R", "P") if self.ros1 else ("d", "k", "r", "p")
        mats = (np.array(coeffs, float), m.K.ravel(), np.eye(3).ravel(), P.ravel())
        roi = self._type("sensor_msgs/msg/RegionOfInterest")(
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        msg = self._type(msgtype)(
            header=self._header(ns, cam.name),
            height=m.height,
            width=m.width,
            distortion_model=model,
            **dict(zip(names, mats, strict=True)),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )
        self._write(topic, msgtype, ns, msg)

    def tf_static(self, ns: int, transforms: list[tuple[str, str, np.ndarray]]) -> None:
        """One `tf2_msgs/TFMessage` on `/tf_static`: (parent, child, parent_from_child)
        each."""
        stamped = []
        for parent, child, T in transforms:
            w, x, y, z = (float(c) for c in quat_wxyz_from_matrix(T[None, :3, :3])[0])
            stamped.append(
                self._type("geometry_msgs/msg/TransformStamped")(
                    header=self._header(ns, parent),
                    child_frame_id=child,
                    transform=self._type("geometry_msgs/msg/Transform")(
                        translation=self._vec(T[:3, 3]),
                        rotation=self._type("geometry_msgs/msg/Quaternion")(
                            x=x, y=y, z=z, w=w
                        ),
                    ),
                )
            )
        msgtype = "tf2_msgs/msg/TFMessage"
        self._write("/tf_static", msgtype, ns, self._type(msgtype)(transforms=stamped))

    def pose(
        self, topic: str, ns: int, position: np.ndarray, quat_wxyz: np.ndarray
    ) -> None:
        """A `geometry_msgs/PoseStamped` of the body in the world."""
        w, x, y, z = (float(c) for c in quat_wxyz)
        px, py, pz = (float(c) for c in position)
        msgtype = "geometry_msgs/msg/PoseStamped"
        msg = self._type(msgtype)(
            header=self._header(ns, "world"),
            pose=self._type("geometry_msgs/msg/Pose")(
                position=self._type("geometry_msgs/msg/Point")(x=px, y=py, z=pz),
                orientation=self._type("geometry_msgs/msg/Quaternion")(
                    x=x, y=y, z=z, w=w
                ),
            ),
        )
        self._write(topic, msgtype, ns, msg)


def write_sequence_bag(
    seq: Sequence,
    path: Path,
    storage: str,
    compressed: bool = False,
    camera_info: bool = False,
) -> dict[str, str]:
    """The IMU (`/imu0`, frame `imu`), cameras (`/camN/image_raw`, frame `camN`) and
    ground truth (`/groundtruth/pose`) of `seq` as a bag, in time order; returns
    topic -> role. With `camera_info`, the calibration as ROS drivers publish it:
    `/camN/camera_info` beside each image and each camera's pose on the IMU in
    `/tf_static` (parent `imu`, child `camN`).
    Stamps come from the sequence's float seconds: exact to a few hundred ns at Unix
    epoch times (float64), not to the nanosecond."""
    import cv2

    def ns(t: np.ndarray) -> np.ndarray:
        return np.round(np.asarray(t) * 1e9).astype(np.int64)

    events: list[tuple[int, int, int]] = []  # (ns, kind, index)
    events += [(int(s), 0, i) for i, s in enumerate(ns(seq.imu.timestamps))]
    for c, stream in enumerate(seq.images):
        events += [(int(s), 1 + c, i) for i, s in enumerate(ns(stream.timestamps))]
    gt = seq.ground_truth
    if gt is not None and not gt.position_only:
        events += [(int(s), -1, i) for i, s in enumerate(ns(gt.timestamps))]
    events.sort()
    roles = {"/imu0": "imu"}
    roles.update({f"/cam{c}/image_raw": f"cam{c}" for c in range(len(seq.images))})
    with BagWriter(path, storage) as bag:
        if camera_info and seq.cameras:
            tf = [("imu", c.name, c.body_from_cam) for c in seq.cameras]
            bag.tf_static(events[0][0], tf)
        for stamp, kind, i in events:
            if kind == 0:
                bag.imu("/imu0", stamp, seq.imu.gyro[i], seq.imu.accel[i])
            elif kind > 0:
                stream = seq.images[kind - 1]
                image = cv2.imread(str(stream.paths[i]), cv2.IMREAD_UNCHANGED)
                if image is None:
                    raise OSError(f"{stream.paths[i]}: cannot read the image")
                name = f"cam{kind - 1}"
                bag.image(f"/{name}/image_raw", stamp, image, compressed, name)
                if camera_info:
                    cam = seq.cameras[kind - 1]
                    bag.camera_info(f"/{name}/camera_info", stamp, cam)
                    roles[f"/{name}/camera_info"] = f"{name} calibration"
            else:
                assert gt is not None
                q = quat_wxyz_from_matrix(gt.world_from_body[i, :3, :3][None])[0]
                bag.pose("/groundtruth/pose", stamp, gt.positions[i], q)
                roles["/groundtruth/pose"] = "ground truth"
    return roles
