"""A video's frames through OpenCV, for the importers of phone recordings and of
videos with an embedded IMU."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import InputError


def video_frames(path: Path) -> Iterator[tuple[int, np.ndarray]]:
    """(stamp ns from the container, grey image) per frame, in file order."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputError(f"{path}: OpenCV cannot open this video (codec or file)")
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                return
            ms = cap.get(cv2.CAP_PROP_POS_MSEC)  # the frame just read
            grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
            yield int(round(ms * 1e6)), grey
    finally:
        cap.release()
