"""Load a trajectory from what users have: TUM, KITTI, EuRoC CSV, run and SfM
folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from frontend.datasets import is_sequence, load_sequence
from frontend.datasets.csvio import read_numeric_csv
from frontend.datasets.euroc import read_ground_truth
from frontend.datasets.tum import read_tum
from frontend.errors import InputError, MissingInputError
from frontend.geometry import make_pose
from frontend.types import Trajectory

from .metrics import to_evo

RUN_FILES = (
    "trajectory.txt",
    "camera_trajectory.txt",
    "stamped_traj_estimate.txt",
    "stamped_groundtruth.txt",
)


def read_kitti(path: Path) -> Trajectory:
    """KITTI poses (12 numbers per line, row-major 3x4); timestamps are the row
    index."""
    first, rest = read_numeric_csv(path, 12, delimiter=None)
    values = np.column_stack([first, rest]).reshape(-1, 3, 4)
    return Trajectory(
        np.arange(len(values), dtype=float),
        make_pose(values[:, :, :3], values[:, :, 3]),
    )


def load_for_evaluation(path: Path):  # -> PoseTrajectory3D | PosePath3D
    """Files through evo's own readers (so numbers equal evo_ape's), folders through
    ours.

    evo keeps what real files contain (repeated stamps, KITTI paths without time);
    our `Trajectory` contract does not allow those, so files stay evo objects here.
    """
    from evo.tools import file_interface

    path = Path(path)
    if path.is_dir():
        for name in RUN_FILES:
            if (path / name).is_file():
                return load_for_evaluation(path / name)
        return to_evo(load_trajectory(path))
    if not path.is_file():
        raise MissingInputError(f"{path}: trajectory file not found")
    load_trajectory(path)  # validates the file with line-numbered errors
    kind = file_format(path)
    if kind == "euroc":
        return file_interface.read_euroc_csv_trajectory(str(path))
    if kind == "kitti":
        return file_interface.read_kitti_poses_file(str(path))
    return file_interface.read_tum_trajectory_file(str(path))


def file_format(path: Path) -> str:
    """ "euroc", "kitti" or "tum", told by the content (a EuRoC CSV exported to
    `X.txt` is still EuRoC), as evo's readers parse them: EuRoC is comma-delimited
    with at least 8 fields, the first an integer stamp in ns (or a `.csv` file, or
    EuRoC's `#timestamp` / `#time(ns)` header); TUM has 8 and KITTI 12
    space-separated numbers."""
    path = Path(path)
    with open(path, encoding="utf-8", errors="replace") as f:
        head = ""
        line = ""
        for ln in f:
            if not ln.strip():
                continue
            if ln.startswith("#"):
                head = head or ln
                continue
            line = ln
            break
    fields = [x.strip() for x in line.split(",")]
    euroc_header = head.lower().replace(" ", "").startswith(("#timestamp", "#time("))
    if path.suffix.lower() == ".csv" or (
        len(fields) > 1 and (euroc_header or (len(fields) >= 8 and fields[0].isdigit()))
    ):
        return "euroc"
    num_cols = len(line.replace(",", " ").split())
    if num_cols == 12:
        return "kitti"
    if num_cols == 8 and len(fields) == 1:
        return "tum"
    if len(fields) > 1:
        raise InputError(
            f"{path}: comma-separated with {len(fields)} columns but not EuRoC CSV"
            " (at least 8 columns, the first the stamp in integer ns); TUM and"
            " KITTI are space-separated"
        )
    raise InputError(
        f"{path}: {num_cols} columns; expected TUM (8), KITTI (12) or EuRoC CSV"
        " (comma-separated, ns stamps, 8 or more columns)"
    )


def load_trajectory(path: Path) -> Trajectory:
    """Any supported trajectory source; a file's format is told by its content
    (`file_format`)."""
    path = Path(path)
    if path.is_dir():
        if is_sequence(path):
            gt = load_sequence(path).ground_truth
            if gt is None:
                raise MissingInputError(f"{path}: sequence without ground truth")
            return gt
        for name in RUN_FILES:
            if (path / name).is_file():
                return load_trajectory(path / name)
        raise MissingInputError(f"{path}: no {' or '.join(RUN_FILES)} in this folder")
    if not path.is_file():
        raise MissingInputError(f"{path}: trajectory file not found")
    kind = file_format(path)
    if kind == "euroc":
        return read_ground_truth(path)
    if kind == "kitti":
        return read_kitti(path)
    return read_tum(path)
