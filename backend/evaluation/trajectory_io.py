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
        from backend.evaluation.metrics import to_evo

        return to_evo(load_trajectory(path))
    if not path.is_file():
        raise MissingInputError(f"{path}: trajectory file not found")
    load_trajectory(path)  # validates the file with line-numbered errors
    if path.suffix == ".csv":
        return file_interface.read_euroc_csv_trajectory(str(path))
    with open(path, encoding="utf-8") as f:
        line = next((ln for ln in f if ln.strip() and not ln.startswith("#")), "")
    if len(line.split()) == 12:
        return file_interface.read_kitti_poses_file(str(path))
    return file_interface.read_tum_trajectory_file(str(path))


def load_trajectory(path: Path) -> Trajectory:
    """Any supported trajectory source; the format is told by name and column count."""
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
    if path.suffix == ".csv":
        return read_ground_truth(path)
    with open(path, encoding="utf-8") as f:
        line = next((ln for ln in f if ln.strip() and not ln.startswith("#")), "")
    num_cols = len(line.replace(",", " ").split())
    if num_cols == 12:
        return read_kitti(path)
    if num_cols == 8:
        return read_tum(path)
    raise InputError(
        f"{path}: {num_cols} columns; expected TUM (8), KITTI (12) or a EuRoC .csv"
    )
