"""`mobivio calibrate SEQUENCE`: camera-IMU rotation, time offset and gyro bias from
the recording itself (no target), with what the motion made observable.

Tracks come from mobivio's frontend (KLT with the anchor refinement) run on every
frame without the gyro's help (the gyro's prediction and frame skipping would lean
on the calibration being estimated); `rotations.py` turns them into frame-to-frame
camera rotations and `gyro_fit.py` fits them to the gyro. The fit is repeated on
the first and second half of the pairs (by time) to show how well the recording
agrees with itself. The translation is not estimated (rotation-only data cannot
see it): the camchain keeps the sequence's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..config import StrEnum
from ..config_ranges import between, nonneg, pos, ranged
from ..errors import InputError
from ..tracking.detect import DetectorConfig
from ..tracking.stereo import StereoConfig
from ..tracking.tracker import FrontendConfig, SkipConfig, run_frontend
from ..types import CameraModel, Sequence, Tracks
from .gyro_fit import FitSettings, GyroCameraFit, fit, residual_at
from .rotations import ImageRotations, RotationModel, image_rotations


class Unobservable(StrEnum):
    REFUSE = "refuse"
    PRIOR = "prior"


@dataclass(frozen=True, kw_only=True)
class SelfCalConfig:
    """Target-free camera-IMU calibration (`mobivio calibrate`)."""

    rotation_model: RotationModel = RotationModel.ROTATION_ONLY
    """How a frame pair's rotation is fitted to its tracks: rotation_only (Kabsch on
    the bearings; exact for turning in place or far scenes) or essential (the
    essential matrix's rotation where the tracks show parallax)."""
    min_parallax_px: float = ranged(1.0, nonneg(1e4))
    """`essential` only: pairs whose rotation-only residual is below this keep the
    rotation-only fit, pixels."""
    span_frames: int = ranged(1, between(1, 100))
    """A pair is frames i and i + span_frames (overlapping pairs): a longer span
    gives the essential matrix a longer baseline."""
    max_features: int = ranged(300, between(20, 100_000))
    """Features the frontend keeps per frame."""
    min_tracks: int = ranged(20, between(5, 100_000))
    """A frame pair with fewer tracks in common is not used."""
    max_td_s: float = ranged(0.3, pos(5.0))
    """The coarse search looks for td within +- this, seconds."""
    td_step_s: float = ranged(0.001, pos(1.0))
    """Grid step of the coarse search, seconds."""
    huber_k: float = ranged(2.0, pos(100))
    """Huber threshold of the refinement, in robust standard deviations."""
    max_iterations: int = ranged(30, between(1, 1000))
    """Gauss-Newton iterations at most."""
    max_rotation_sigma_deg: float = ranged(0.1, pos(180))
    """A rotation axis whose standard deviation exceeds this is unobservable:
    neither estimated nor written, degrees (0.1: a third of the 0.3 deg the
    simulated checks ask for)."""
    max_td_sigma_s: float = ranged(0.002, pos(1.0))
    """td whose standard deviation exceeds this is reported as unobservable, as
    is a td whose correlation peak is at the edge of the search, below
    `min_td_correlation`, or from a motion that turns about no axis at
    `min_rate_rad_s` (the standard deviation assumes white residuals: on the real
    clip's vibration-only first half it read 0.17 ms for a peak at -196 ms),
    seconds."""
    min_td_correlation: float = ranged(0.8, between(-1.0, 1.0))
    """Pearson correlation of the angular speeds at the coarse peak below which
    td is unobservable."""
    min_rate_rad_s: float = ranged(0.05, nonneg(100))
    """A camera axis counts as excited when the RMS rate about it reaches this,
    rad/s (the rotation's observability is `max_rotation_sigma_deg`; td needs one
    excited axis)."""
    unobservable: Unobservable = Unobservable.REFUSE
    """With an unobservable axis: refuse (no camchain written) or prior (written
    with the sequence's rotation about the unobservable axes, said in the file)."""
    windows: int = ranged(2, between(0, 10))
    """Also fit this many consecutive windows of equal duration (0: none)."""

    def settings(self) -> FitSettings:
        return FitSettings(
            self.max_td_s,
            self.td_step_s,
            self.huber_k,
            self.max_iterations,
            self.max_rotation_sigma_deg,
            self.max_td_sigma_s,
            self.min_rate_rad_s,
            self.min_td_correlation,
        )


@dataclass(frozen=True)
class WindowFit:
    t0: float
    t1: float
    fit: GyroCameraFit | None  # None: too few pairs
    reason: str = ""


@dataclass(frozen=True)
class SelfCalResult:
    camera: CameraModel
    body_from_cam: np.ndarray  # (4, 4): the estimate (translation as written)
    written_body_from_cam: np.ndarray  # (4, 4): the sequence's
    written_td_s: float | None
    rotations: ImageRotations
    fit: GyroCameraFit
    reference_residual_deg: tuple[float, float]  # (RMS, median) written R, td
    windows: list[WindowFit] = field(default_factory=list)
    intrinsics_source: str = ""

    @property
    def all_observable(self) -> bool:
        return bool(np.all(self.fit.observable))


def calibration_frontend(conf: SelfCalConfig):
    """The frontend configuration used (every frame, no gyro, mono)."""
    return FrontendConfig(
        detector=DetectorConfig(max_features=conf.max_features),
        stereo=StereoConfig(enabled=False),
        skip=SkipConfig(max_in_row=0),
        use_imu_prediction=False,
    )


def track(conf: SelfCalConfig, seq: Sequence) -> Tracks:
    tracks, _ = run_frontend(calibration_frontend(conf), seq)
    assert tracks is not None
    return tracks


def with_camera(seq: Sequence, camera: CameraModel) -> Sequence:
    """The sequence with cam0's intrinsics replaced (mono: cam1 dropped)."""
    cam0 = dataclasses.replace(seq.cameras[0], model=camera)
    images = dataclasses.replace(seq.images[0], size=(camera.width, camera.height))
    return dataclasses.replace(seq, cameras=(cam0,), images=(images,))


def calibrate(
    conf: SelfCalConfig,
    seq: Sequence,
    camera: CameraModel | None = None,
    tracks: Tracks | None = None,
    intrinsics_source: str = "",
) -> SelfCalResult:
    """The whole calibration of cam0 against the IMU (see the module doc)."""
    seq = with_camera(seq, camera or seq.cameras[0].model)
    model = seq.cameras[0].model
    if tracks is None:
        tracks = track(conf, seq)
    rot = image_rotations(
        tracks,
        model,
        conf.rotation_model,
        conf.min_tracks,
        conf.min_parallax_px,
        conf.span_frames,
    )
    if len(rot) < 20:
        raise InputError(
            f"{seq.root}: only {len(rot)} frame pairs with {conf.min_tracks}+ tracks"
            " in common; calibration needs a textured scene and a longer recording"
        )
    written = seq.cameras[0].body_from_cam
    result = fit(seq.imu, rot, written[:3, :3], conf.settings())
    td_ref = seq.td_s or 0.0
    reference = residual_at(seq.imu, rot, written[:3, :3], td_ref, conf.huber_k)
    body_from_cam = written.copy()
    body_from_cam[:3, :3] = result.body_from_cam_rot
    return SelfCalResult(
        model,
        body_from_cam,
        written,
        seq.td_s,
        rot,
        result,
        reference,
        window_fits(conf, seq, rot),
        intrinsics_source,
    )


def window_fits(conf: SelfCalConfig, seq: Sequence, rot: ImageRotations):
    """Fits on `conf.windows` consecutive windows of equal duration."""
    out: list[WindowFit] = []
    if conf.windows < 1:
        return out
    edges = np.linspace(rot.t0[0], rot.t1[-1], conf.windows + 1)
    written = seq.cameras[0].body_from_cam[:3, :3]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        keep = (rot.t0 >= a) & (rot.t1 <= b)
        if keep.sum() < 20:
            out.append(WindowFit(a, b, None, f"{int(keep.sum())} pairs"))
            continue
        try:
            out.append(
                WindowFit(
                    a, b, fit(seq.imu, rot.subset(keep), written, conf.settings())
                )
            )
        except np.linalg.LinAlgError as exc:
            out.append(WindowFit(a, b, None, f"singular ({exc})"))
    return out
