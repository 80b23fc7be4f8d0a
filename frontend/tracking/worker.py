"""The frontend in a child process of its own (`parallel_frontend`): frames to a
queue as they are tracked.

Here rather than beside the smoother's loop in backend/vio/pipeline.py: a spawned
child imports the module of its target, and this one leaves out GTSAM and the
backend (the child's first frame ~0.2 s sooner, timed from the spawn to the first
frame in the parent; docs/log/2026-12-24-speed-sessions-7-21.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2

from ..process import die_with_parent, put_watched
from ..types import Sequence
from .tracker import FrontendConfig, run_frontend


def frontend_process(
    conf: FrontendConfig,
    seq: Sequence,
    tracks_file: Path,
    queue: Any,
    parent: int,
    threads: int = 0,
) -> None:
    """Runs in a spawned process that dies with its parent, with `threads` OpenCV
    threads (0: OpenCV's default); puts ("frame", FrameResult)..., then ("done",
    FrontendStats), or ("error", exception) on `queue`. The track table goes to
    `tracks_file`, not the queue."""
    die_with_parent(parent)
    if threads > 0:
        cv2.setNumThreads(threads)
    try:
        _, stats = run_frontend(
            conf, seq, lambda f: put_watched(queue, ("frame", f), parent), tracks_file
        )
        put_watched(queue, ("done", stats), parent)
    except BaseException as exc:  # hand every failure to the parent, which re-raises
        put_watched(queue, ("error", exc), parent)
