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
from ..types import Sequence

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
        self, topic: str, ns: int, image: np.ndarray, compressed: bool = False
    ) -> None:
        """A grayscale (uint8: mono8, uint16: mono16) or BGR (bgr8) image."""
        if compressed:
            import cv2

            ok, png = cv2.imencode(".png", image)
            assert ok
            msgtype = "sensor_msgs/msg/CompressedImage"
            msg = self._type(msgtype)(
                header=self._header(ns, "cam"), format="png", data=png.ravel()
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
            header=self._header(ns, "cam"),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,  # numpy's native order on every platform mobivio runs on
            step=data.size // h,
            data=data,
        )
        self._write(topic, msgtype, ns, msg)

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
    seq: Sequence, path: Path, storage: str, compressed: bool = False
) -> dict[str, str]:
    """The IMU (`/imu0`), cameras (`/camN/image_raw`) and ground truth
    (`/groundtruth/pose`) of `seq` as a bag, in time order; returns topic -> role.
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
        for stamp, kind, i in events:
            if kind == 0:
                bag.imu("/imu0", stamp, seq.imu.gyro[i], seq.imu.accel[i])
            elif kind > 0:
                stream = seq.images[kind - 1]
                image = cv2.imread(str(stream.paths[i]), cv2.IMREAD_UNCHANGED)
                if image is None:
                    raise OSError(f"{stream.paths[i]}: cannot read the image")
                bag.image(f"/cam{kind - 1}/image_raw", stamp, image, compressed)
            else:
                assert gt is not None
                q = quat_wxyz_from_matrix(gt.world_from_body[i, :3, :3][None])[0]
                bag.pose("/groundtruth/pose", stamp, gt.positions[i], q)
                roles["/groundtruth/pose"] = "ground truth"
    return roles
