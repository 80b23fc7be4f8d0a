"""COLMAP baseline (pycolmap): SIFT, sequential matching, incremental mapping on the
images of a sequence with its known intrinsics."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from frontend.config import StrEnum
from frontend.config_ranges import COUNT, SEED, between, pos, ranged
from frontend.errors import InputError
from frontend.geometry import inverse, make_pose
from frontend.types import DistortionModel, Sequence, Trajectory

from .gyro_check import GyroCheckConfig

logger = logging.getLogger(__name__)


class Matching(StrEnum):
    SEQUENTIAL = "sequential"
    EXHAUSTIVE = "exhaustive"


@dataclass(frozen=True, kw_only=True)
class SfmConfig:
    camera: int = ranged(0, between(0, 9))
    """Which camera of the sequence to reconstruct (0 = cam0)."""
    frame_step: int = ranged(1, COUNT)
    """Use every n-th frame."""
    max_frames: int | None = ranged(None, between(2, 1_000_000))
    """At most this many frames (after frame_step); None: all."""
    max_num_features: int = ranged(2048, between(1, 100_000))
    """SIFT features per image (COLMAP's default is 8192; time grows with it)."""
    first_octave: int = ranged(0, between(-1, 8))
    """SIFT first octave (-1 upsamples: more features, slower)."""
    matching: Matching = Matching.SEQUENTIAL
    """sequential (video) or exhaustive (small unordered sets, wide baselines)."""
    overlap: int = ranged(20, COUNT)
    """Sequential matching: each image is matched with this many following images."""
    abs_pose_min_num_inliers: int = ranged(30, between(3, 1_000_000))
    """Inliers needed to register an image (COLMAP's default 30)."""
    init_min_num_inliers: int = ranged(100, between(3, 1_000_000))
    """Inliers needed by the initial pair (COLMAP's default 100)."""
    init_min_tri_angle_deg: float = ranged(8.0, pos(180))
    """Triangulation angle the initial pair needs, degrees (COLMAP's 16 fails on short
    hand-held clips whose matched frames are close together)."""
    loop_detection: bool = False
    """Vocabulary-tree loop detection in sequential matching (needs a vocabulary
    file)."""
    refine_focal_length: bool = False
    """Bundle adjustment refines the focal length."""
    refine_extra_params: bool = False
    """Bundle adjustment refines the distortion parameters."""
    num_threads: int = ranged(-1, between(-1, 1024))
    """Threads for COLMAP (-1: all cores)."""
    seed: int = ranged(0, SEED)
    """COLMAP's random seed (deterministic mapping)."""
    gyro_check: GyroCheckConfig = field(default_factory=GyroCheckConfig)
    """The reconstruction's relative rotations checked against the integrated gyro
    (a reconstruction that disagrees is flagged and not used as a reference)."""


@dataclass(frozen=True)
class SfmResult:
    model_dir: Path  # pycolmap reconstruction folder
    camera_trajectory: (
        Trajectory  # world_from_cam of registered images, COLMAP's frame and scale
    )
    points: np.ndarray  # (N, 3) COLMAP's frame and scale
    num_images: int
    registered: list[str]
    lost: list[str]
    timings_s: dict[str, float]


def colmap_camera(seq: Sequence, index: int) -> tuple[str, str]:
    """COLMAP camera model name and parameter string for a sequence camera."""
    m = seq.cameras[index].model
    fx, fy, cx, cy = m.intrinsics
    # COLMAP puts the pixel origin at the image corner (centre of the first pixel at
    # 0.5); OpenCV at the first pixel's centre: shift the principal point by +0.5
    cx, cy = cx + 0.5, cy + 0.5
    k = m.distortion_coeffs
    if m.distortion_model is DistortionModel.EQUIDISTANT:
        return "OPENCV_FISHEYE", ",".join(f"{v:.12g}" for v in (fx, fy, cx, cy, *k))
    if m.distortion_model is DistortionModel.RADTAN:
        return "OPENCV", ",".join(f"{v:.12g}" for v in (fx, fy, cx, cy, *k))
    return "PINHOLE", ",".join(f"{v:.12g}" for v in (fx, fy, cx, cy))


def reconstruct(
    conf: SfmConfig,
    image_dir: Path,
    names: list[str],
    camera_model: str,
    camera_params: str,
    work_dir: Path,
):  # -> tuple[pycolmap.Reconstruction, Path, dict[str, float]]
    """SIFT, sequential matching and incremental mapping of `names` in `image_dir`.

    Returns the largest model, its folder and the time of each stage.
    """
    import pycolmap

    pycolmap.logging.minloglevel = (
        2 if not logger.isEnabledFor(logging.DEBUG) else 0
    )  # glog: errors only
    work_dir.mkdir(parents=True, exist_ok=True)
    db = work_dir / "database.db"
    db.unlink(missing_ok=True)
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = camera_model
    reader.camera_params = camera_params
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.sift.max_num_features = conf.max_num_features
    extraction.sift.first_octave = conf.first_octave
    extraction.num_threads = conf.num_threads
    extraction.use_gpu = False
    timings = {}
    start = time.perf_counter()
    pycolmap.extract_features(
        db,
        image_dir,
        image_names=names,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=reader,
        extraction_options=extraction,
        device=pycolmap.Device.cpu,
    )
    timings["extract_s"] = time.perf_counter() - start
    pairing = pycolmap.SequentialPairingOptions()
    pairing.overlap = conf.overlap
    pairing.loop_detection = conf.loop_detection
    matching = pycolmap.FeatureMatchingOptions()
    matching.use_gpu = False
    matching.num_threads = conf.num_threads
    start = time.perf_counter()
    if conf.matching is Matching.EXHAUSTIVE:
        pycolmap.match_exhaustive(
            db, matching_options=matching, device=pycolmap.Device.cpu
        )
    else:
        pycolmap.match_sequential(
            db,
            matching_options=matching,
            pairing_options=pairing,
            device=pycolmap.Device.cpu,
        )
    timings["match_s"] = time.perf_counter() - start
    options = pycolmap.IncrementalPipelineOptions()
    options.ba_refine_focal_length = conf.refine_focal_length
    options.ba_refine_extra_params = conf.refine_extra_params
    options.ba_refine_principal_point = False
    options.random_seed = conf.seed
    options.mapper.abs_pose_min_num_inliers = conf.abs_pose_min_num_inliers
    options.mapper.init_min_num_inliers = conf.init_min_num_inliers
    options.mapper.init_min_tri_angle = conf.init_min_tri_angle_deg
    options.num_threads = conf.num_threads
    start = time.perf_counter()
    models = pycolmap.incremental_mapping(db, image_dir, work_dir / "sparse", options)
    timings["map_s"] = time.perf_counter() - start
    timings["total_s"] = sum(timings.values())
    if not models:
        raise InputError(
            f"{image_dir}: COLMAP registered no images (too little texture or overlap?)"
        )
    best_id = max(models, key=lambda k: models[k].num_reg_images())
    return models[best_id], work_dir / "sparse" / str(best_id), timings


def world_from_cam(image) -> np.ndarray:  # image: pycolmap.Image
    pose = image.cam_from_world()
    return inverse(make_pose(pose.rotation.matrix(), pose.translation))


def _readable(stream, idx: list[int]) -> list[int]:  # stream: ImageStream
    """The images `run` would use: unreadable, truncated or wrongly sized ones are
    skipped with a warning (COLMAP would read a truncated PNG's first rows)."""
    ok = []
    for i in idx:
        try:
            stream.load(i)
            ok.append(i)
        except InputError as exc:
            logger.warning("%s frame %d skipped: %s", stream.camera, i, exc)
    return ok


def run_sfm(conf: SfmConfig, seq: Sequence, work_dir: Path) -> SfmResult:
    """Reconstruct the images of one camera; `work_dir` receives database and model."""
    if conf.camera >= len(seq.images):
        raise InputError(
            f"{seq.root}: no camera {conf.camera} (the sequence has {len(seq.images)})"
        )
    stream = seq.images[conf.camera]
    idx = _readable(stream, list(range(0, len(stream), conf.frame_step)))
    idx = idx[: conf.max_frames]
    if len(idx) < 3:
        raise InputError(
            f"{seq.root}: only {len(idx)} images selected; COLMAP needs at least 3"
        )
    names = [stream.paths[i].name for i in idx]
    stamps = {stream.paths[i].name: float(stream.timestamps[i]) for i in idx}
    rec, model_dir, timings = reconstruct(
        conf, stream.paths[0].parent, names, *colmap_camera(seq, conf.camera), work_dir
    )
    reg = sorted(
        ((stamps[img.name], img) for img in rec.images.values() if img.has_pose),
        key=lambda x: x[0],
    )
    registered = [img.name for _, img in reg]
    lost = [n for n in names if n not in set(registered)]
    if lost:
        logger.warning(
            "COLMAP did not register %d of %d images (first: %s)",
            len(lost),
            len(names),
            lost[0],
        )
    points = (
        np.array([p.xyz for p in rec.points3D.values()])
        if rec.num_points3D()
        else np.empty((0, 3))
    )
    traj = Trajectory(
        np.array([t for t, _ in reg]), np.stack([world_from_cam(img) for _, img in reg])
    )
    return SfmResult(model_dir, traj, points, len(names), registered, lost, timings)
