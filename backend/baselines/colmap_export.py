"""The VIO's camera poses as a COLMAP model (cameras, images; points optional), so a
COLMAP user can seed `point_triangulator` (sparse from known poses) and dense
reconstruction with them.

Images are the frames with a pose in the run's trajectory file, for every camera of
the sequence: cam_from_world = inverse(world_from_body @ body_from_cam). The model's
points2D are empty, as COLMAP's "reconstruct sparse model from known poses" recipe
expects (feature_extractor, matcher, then point_triangulator on this model). Image
names are relative to the common folder of the cameras' image folders, recorded as
`image_path` in export.json (pass it to COLMAP's `--image_path`). COLMAP pairs a
model with a database by image and camera id and checks the camera models, and its
feature extractor numbers new images in no fixed order: so the export also writes
`database.db` holding the model's rigs, cameras, frames and images (no features),
which the extractor keeps (`write_database`), and `image_list.txt`.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from frontend.datasets.atomic import atomic_dir, write_text_atomic
from frontend.errors import InputError
from frontend.geometry import inverse
from frontend.types import Sequence, Trajectory

from .sfm import colmap_camera

if TYPE_CHECKING:  # pycolmap (~1 s) is imported by the export only
    import pycolmap

logger = logging.getLogger(__name__)

MAX_STAMP_DIFF_S = 1e-3
"""A pose belongs to the image whose stamp is this close once the pose's time is
taken back to the camera clock (run frames are stamped t_cam + td, with the td in use
then: `RunFolder.pose_td`). Far below an image interval, so a pose never pairs with
a neighbouring frame's image."""


@dataclass(frozen=True)
class ColmapExport:
    """What was put into the model."""

    image_path: Path  # root the image names are relative to
    num_images: dict[str, int]  # camera name -> images with a pose
    num_points: int
    cameras: list[dict[str, str]]  # name, COLMAP model, params; camera-id order


def _image_root(seq: Sequence) -> Path:
    folders = [str(Path(s.paths[0]).parent.resolve()) for s in seq.images if s.paths]
    if not folders:
        raise InputError(f"{seq.root}: the sequence has no images")
    return Path(os.path.commonpath(folders))


def matched_frames(
    traj: Trajectory, stamps: np.ndarray, td_s: float | np.ndarray = 0.0
) -> tuple[np.ndarray, ...]:
    """(pose rows, image indices) of poses whose time matches an image stamp (camera
    clock). `td_s`: the camera-IMU offset each pose was placed with (one value, or
    one per pose; t_imu = t_cam + td)."""
    if len(stamps) == 0:
        return np.empty(0, int), np.empty(0, int)
    stamps = np.asarray(stamps, float)
    t = traj.timestamps - np.asarray(td_s, float)  # the poses in the camera clock
    if len(stamps) == 1:
        j = np.zeros(len(t), int)
    else:  # the nearer of the two stamps around each pose
        j = np.clip(np.searchsorted(stamps, t), 1, len(stamps) - 1)
        j = np.where(np.abs(stamps[j - 1] - t) <= np.abs(stamps[j] - t), j - 1, j)
    ok = np.abs(stamps[j] - t) <= MAX_STAMP_DIFF_S
    return np.flatnonzero(ok), j[ok]


def build_reconstruction(
    traj: Trajectory,
    seq: Sequence,
    points: np.ndarray | None = None,
    td_s: float | np.ndarray = 0.0,
) -> tuple[pycolmap.Reconstruction, ColmapExport]:
    """A pycolmap Reconstruction with one camera per sequence camera and one posed
    image per matched frame (COLMAP ids start at 1)."""
    import pycolmap

    if not hasattr(pycolmap.Reconstruction, "add_image_with_trivial_frame"):
        raise InputError(
            f"the COLMAP export needs pycolmap >= 4.0 (installed"
            f" {pycolmap.__version__}): pip install -U 'pycolmap>=4,<5'"
        )
    rec = pycolmap.Reconstruction()
    root = _image_root(seq)
    counts: dict[str, int] = {}
    cameras = []
    image_id = 1
    for cam_index, (calib, stream) in enumerate(
        zip(seq.cameras, seq.images, strict=True)
    ):
        model_name, params = colmap_camera(seq, cam_index)
        camera = pycolmap.Camera(
            model=model_name,
            width=calib.model.width,
            height=calib.model.height,
            params=[float(v) for v in params.split(",")],
            camera_id=cam_index + 1,
        )
        rec.add_camera_with_trivial_rig(camera)
        cameras.append({"name": calib.name, "model": model_name, "params": params})
        rows, idx = matched_frames(traj, stream.timestamps, td_s)
        world_from_cam = traj.world_from_body[rows] @ calib.body_from_cam
        for i, T in zip(idx, world_from_cam, strict=True):
            cam_from_world = inverse(T)
            name = Path(stream.paths[i]).resolve().relative_to(root).as_posix()
            image = pycolmap.Image(
                name=name, camera_id=cam_index + 1, image_id=image_id
            )
            rec.add_image_with_trivial_frame(
                image, pycolmap.Rigid3d(cam_from_world[:3, :])
            )
            image_id += 1
        counts[calib.name] = len(rows)
        if len(rows) < len(traj):
            logger.warning(
                "%s: %d of %d poses match no image stamp",
                calib.name,
                len(traj) - len(rows),
                len(traj),
            )
    if image_id == 1:
        raise InputError(
            f"{seq.root}: no pose of the run matches an image stamp (camera-IMU"
            " offset taken into account): is this the run's sequence?"
        )
    num_points = 0
    if points is not None:
        for xyz in np.asarray(points, float):
            rec.add_point3D(xyz, pycolmap.Track())
        num_points = len(points)
    return rec, ColmapExport(root, counts, num_points, cameras)


def write_database(rec: pycolmap.Reconstruction, path: Path) -> None:
    """A COLMAP database holding the model's rigs, cameras, frames and images with
    their ids (no features): COLMAP's feature extractor keeps an image that is
    already in the database, with its id and camera, so `point_triangulator` then
    pairs database and model (it matches them by id)."""
    import pycolmap

    db = pycolmap.Database.open(path)
    try:
        for camera_id in sorted(rec.cameras):
            db.write_camera(rec.cameras[camera_id], use_camera_id=True)
        for rig_id in sorted(rec.rigs):
            db.write_rig(rec.rigs[rig_id], use_rig_id=True)
        for frame_id in sorted(rec.frames):
            db.write_frame(rec.frames[frame_id], use_frame_id=True)
        for image_id in sorted(rec.images):
            db.write_image(rec.images[image_id], use_image_id=True)
    finally:
        db.close()


@dataclass(frozen=True, kw_only=True)
class ColmapModel:
    """A run's camera poses as a COLMAP text model with its database (a seed for
    `point_triangulator`), `image_list.txt` and `export.json`."""

    reconstruction: pycolmap.Reconstruction
    """The model (one camera per sequence camera, one image per matched pose)."""
    info: ColmapExport
    """What was put into it."""
    run_path: Path
    """The run folder."""
    trajectory_name: str
    """The run's file the poses came from."""

    folder = True

    def outputs(self, out: Path) -> list[Path]:
        return [out]

    def write(self, out: Path) -> None:
        rec, info = self.reconstruction, self.info
        with atomic_dir(out) as tmp:
            rec.write_text(str(tmp))
            # point_triangulator pairs database and model by id: a database holding
            # the model's images and cameras keeps them through feature extraction
            write_database(rec, tmp / "database.db")
            names = [rec.images[i].name for i in sorted(rec.images)]
            write_text_atomic(tmp / "image_list.txt", "\n".join(names) + "\n")
            meta = {
                "run": str(self.run_path.resolve()),
                "trajectory": self.trajectory_name,
                "image_path": str(info.image_path),
                "cameras": info.cameras,
                "num_images": info.num_images,
                "num_points": info.num_points,
            }
            write_text_atomic(tmp / "export.json", json.dumps(meta, indent=1))

    def summary(self, out: Path) -> str:
        return f"wrote {out}: COLMAP model, images {self.info.num_images}"
