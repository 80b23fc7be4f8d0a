import numpy as np
import pytest

from frontend.datasets.tum import read_tum, write_tum
from frontend.errors import InputError
from frontend.geometry import exp_so3, make_pose
from frontend.types import Trajectory

from .conftest import shared


def test_tum_write_read_round_trip(tmp_path, rng):
    n = 30
    traj = Trajectory(
        1.4e9 + np.cumsum(rng.uniform(0.01, 0.1, n)),
        make_pose(exp_so3(rng.normal(size=(n, 3))), rng.normal(size=(n, 3))),
    )
    write_tum(tmp_path / "t.txt", traj)
    back = read_tum(tmp_path / "t.txt")
    np.testing.assert_array_equal(back.timestamps, traj.timestamps)
    np.testing.assert_allclose(back.world_from_body, traj.world_from_body, atol=1e-15)
    assert not list(tmp_path.glob("*.tmp"))


def test_tum_bad_row_names_line(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("# t x y z qx qy qz qw\n0 0 0 0 0 0 0 1\n1 0 0 x 0 0 0 1\n")
    with pytest.raises(InputError, match=r"bad.txt: line 3: 'x' is not a number"):
        read_tum(path)
    path.write_text("0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match="line 2 has 7 columns, expected 8"):
        read_tum(path)
    path.write_text("0 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match="line 3: timestamps not increasing"):
        read_tum(path)


def test_reads_real_euroc_ground_truth():
    traj = read_tum(shared("groundtruth/euroc/V1_01_easy_original.txt"))
    assert len(traj) > 20000
    assert 55 < traj.path_length_m < 65  # V1_01_easy is a 58.6 m flight
