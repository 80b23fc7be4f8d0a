"""Checks of a loaded sequence as a whole: IMU coverage of the images, image size."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from ..errors import InputError
from ..types import ImageSizeError, ImageStream, Sequence

logger = logging.getLogger(__name__)


def _keep(stream: ImageStream, keep: np.ndarray) -> ImageStream:
    return dataclasses.replace(
        stream,
        timestamps=stream.timestamps[keep],
        paths=tuple(p for p, k in zip(stream.paths, keep, strict=True) if k),
    )


def imu_coverage(seq: Sequence) -> Sequence:
    """Drop frames outside the IMU's time span (with a warning, counted in
    `frames_without_imu`); InputError when no cam0 frame has IMU around it."""
    if not seq.images or len(seq.images[0]) == 0:
        return seq
    t = seq.imu.timestamps
    first, last = seq.images[0].timestamps[[0, -1]]
    if len(t) < 2:
        raise InputError(
            f"{seq.root}: the IMU has {len(t)} sample(s); it must cover the images"
            f" ({first:.3f} to {last:.3f} s)"
        )
    covered = [(s.timestamps >= t[0]) & (s.timestamps <= t[-1]) for s in seq.images]
    n_left = int(covered[0].sum())
    if n_left < 2:
        raise InputError(
            f"{seq.root}: the IMU ({t[0]:.3f} to {t[-1]:.3f} s) covers {n_left} of"
            f" the {len(covered[0])} cam0 images ({first:.3f} to {last:.3f} s);"
            " check the IMU and camera clocks"
        )
    dropped = len(covered[0]) - n_left
    if dropped == 0 and all(c.all() for c in covered):
        return seq
    logger.warning(
        "%s: %d of %d cam0 frames lie outside the IMU's %.3f to %.3f s and are dropped",
        seq.root,
        dropped,
        len(covered[0]),
        t[0],
        t[-1],
    )
    images = tuple(_keep(s, c) for s, c in zip(seq.images, covered, strict=True))
    return dataclasses.replace(seq, images=images, frames_without_imu=dropped)


def imu_signal(seq: Sequence) -> None:
    """InputError for an IMU log that holds no signal (all zeros: a dead sensor or a
    placeholder file; raw specific force at rest reads about 9.81 m/s^2)."""
    imu = seq.imu
    if (
        len(imu)
        and np.all(np.abs(imu.accel) < 1e-9)
        and np.all(np.abs(imu.gyro) < 1e-9)
    ):
        raise InputError(
            f"{seq.root}: every IMU sample is zero (gyro and accel); the IMU log"
            " holds no measurements"
        )


def image_sizes(seq: Sequence) -> Sequence:
    """Each stream checks its images against its camera's resolution; the first image
    of each stream is read now, so a wrong `resolution` fails at load."""
    streams = []
    for cam, stream in zip(seq.cameras, seq.images, strict=True):
        stream = dataclasses.replace(stream, size=(cam.model.width, cam.model.height))
        for i in range(min(len(stream), 3)):  # a corrupt image is the frontend's case
            try:
                stream.load(i)
                break
            except ImageSizeError:
                raise
            except InputError:
                continue
        streams.append(stream)
    return dataclasses.replace(seq, images=tuple(streams))


def check_sequence(seq: Sequence) -> Sequence:
    """The sequence with the checks above applied (a new object)."""
    imu_signal(seq)
    return image_sizes(imu_coverage(seq))
