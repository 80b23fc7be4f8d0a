import pytest

from .conftest import run_cli


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["simulate"],
        ["info"],
        ["imu"],
        ["imu", "characterize"],
        ["run"],
        ["sfm"],
        ["eval"],
        ["compare"],
        ["experiment"],
    ],
)
def test_help(args):
    result = run_cli(*args, "--help")
    assert result.returncode == 0 and "usage: mobivio" in result.stdout


def test_unknown_command():
    result = run_cli("fly")
    assert result.returncode == 2 and "invalid choice" in result.stderr
