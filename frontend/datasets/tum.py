"""TUM trajectory files: `t x y z qx qy qz qw` per line, t in seconds."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..geometry import make_pose, quat_wxyz_from_matrix
from ..types import Trajectory
from .atomic import write_text_atomic
from .csvio import check_increasing, read_numeric_csv, rotations_from_rows

logger = logging.getLogger(__name__)


def read_tum(path: Path) -> Trajectory:
    """Read a TUM trajectory (space separated, `#` comments)."""
    path = Path(path)
    t, values = read_numeric_csv(path, 8, delimiter=None)
    dup = np.r_[False, np.diff(t) == 0]
    if (
        dup.any()
    ):  # real files (TUM RGB-D, some SLAM outputs) repeat stamps: keep the first
        logger.warning(
            "%s: %d rows repeat the previous timestamp and are skipped",
            path,
            int(dup.sum()),
        )
        t, values = t[~dup], values[~dup]
    check_increasing(path, t)
    quat_xyzw = values[:, 3:7]
    quat_wxyz = quat_xyzw[:, [3, 0, 1, 2]]
    return Trajectory(
        t, make_pose(rotations_from_rows(path, quat_wxyz), values[:, 0:3])
    )


def format_tum(traj: Trajectory) -> str:
    """TUM text for `traj` (full float precision, so a write-read round trip is
    exact)."""
    quat_xyzw = quat_wxyz_from_matrix(traj.world_from_body[:, :3, :3])[:, [1, 2, 3, 0]]
    rows = np.hstack([traj.timestamps[:, None], traj.positions, quat_xyzw])
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    lines += [" ".join(f"{x:.17g}" for x in row) for row in rows]
    return "\n".join(lines) + "\n"


def write_tum(path: Path, traj: Trajectory) -> None:
    """Write `traj` atomically (temporary file, then rename)."""
    write_text_atomic(path, format_tum(traj))
