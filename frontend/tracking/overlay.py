"""Tracks drawn on images, for reports (OpenCV drawing, PNG)."""

from __future__ import annotations

import cv2
import numpy as np

from ..types import Sequence, Tracks


def _trails(tracks: Tracks, frame: int, history: int) -> dict[int, np.ndarray]:
    left = tracks.cameras() == 0
    sel = left & (tracks.frame_idx <= frame) & (tracks.frame_idx > frame - history)
    alive = set(tracks.track_id[left & (tracks.frame_idx == frame)].tolist())
    out: dict[int, list] = {}
    for f, t, uv in zip(
        tracks.frame_idx[sel], tracks.track_id[sel], tracks.uv[sel], strict=True
    ):
        if int(t) in alive:
            out.setdefault(int(t), []).append((f, uv))
    return {
        t: np.array([p for _, p in sorted(v, key=lambda x: x[0])])
        for t, v in out.items()
    }


def draw_tracks(
    seq: Sequence, tracks: Tracks, frame: int, history: int = 10
) -> np.ndarray:
    """BGR image: cam0 with track trails (colour = age), and cam1 matches beside it if
    any."""
    left = cv2.cvtColor(seq.images[0].load(frame), cv2.COLOR_GRAY2BGR)
    for trail in _trails(tracks, frame, history).values():
        age = min(len(trail), history) / history
        colour = (int(255 * (1 - age)), int(255 * age), 0)
        cv2.polylines(
            left, [np.round(trail).astype(np.int32)], False, colour, 1, cv2.LINE_AA
        )
        cv2.circle(
            left,
            tuple(int(v) for v in np.round(trail[-1])),
            2,
            (0, 0, 255),
            -1,
            cv2.LINE_AA,
        )
    n_left = int(np.sum((tracks.frame_idx == frame) & (tracks.cameras() == 0)))
    cv2.putText(
        left,
        f"cam0 frame {frame}: {n_left} tracks",
        (8, 20),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.55,
        (0, 255, 255),
        1,
        cv2.LINE_AA,
    )
    right_rows = (tracks.frame_idx == frame) & (tracks.cameras() == 1)
    if not seq.is_stereo or not right_rows.any():
        return left
    t = seq.images[0].timestamps[frame]
    j = int(np.argmin(np.abs(seq.images[1].timestamps - t)))
    right = cv2.cvtColor(seq.images[1].load(j), cv2.COLOR_GRAY2BGR)
    canvas = np.hstack([left, right])
    width = left.shape[1]
    left_rows = (tracks.frame_idx == frame) & (tracks.cameras() == 0)
    pos: dict[int, np.ndarray] = dict(
        zip(tracks.track_id[left_rows].tolist(), tracks.uv[left_rows], strict=True)
    )
    for tid, uv_r in zip(
        tracks.track_id[right_rows], tracks.uv[right_rows], strict=True
    ):
        uv_l = np.round(pos[int(tid)])
        a = (int(uv_l[0]), int(uv_l[1]))
        b = (int(round(uv_r[0])) + width, int(round(uv_r[1])))
        cv2.line(canvas, a, b, (0, 200, 0), 1, cv2.LINE_AA)
        cv2.circle(canvas, b, 2, (0, 0, 255), -1, cv2.LINE_AA)
    cv2.putText(
        canvas,
        f"cam1: {int(right_rows.sum())} stereo matches",
        (width + 8, 20),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.55,
        (0, 255, 255),
        1,
        cv2.LINE_AA,
    )
    return canvas
