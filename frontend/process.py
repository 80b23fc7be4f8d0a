"""A worker process that dies with its parent (no orphan after kill -9 of mobivio)."""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import queue as queue_module
import signal
import sys
from typing import Any

logger = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
POLL_S = 1.0
"""How often a blocked `put_watched` checks that its parent is alive, seconds."""


def die_with_parent(parent_pid: int) -> None:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux), and exit
    now if the parent is already gone (it may die before the request is made)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:
        os._exit(1)


def put_watched(queue: Any, item: Any, parent_pid: int) -> None:
    """`queue.put(item)` that gives up, exiting the process, once the parent is gone
    (where the parent-death signal is not available: a full queue would block for
    ever)."""
    while True:
        try:
            queue.put(item, timeout=POLL_S)
            return
        except queue_module.Full:
            if os.getppid() != parent_pid:
                logger.warning("parent process %d is gone; frontend exits", parent_pid)
                os._exit(1)
