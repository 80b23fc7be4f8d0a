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
        ["imu", "consistency"],
        ["run"],
        ["sfm"],
        ["eval"],
        ["compare"],
        ["experiment"],
        ["export"],
        ["export-noise"],
        ["view"],
    ],
)
def test_help(args):
    result = run_cli(*args, "--help")
    assert result.returncode == 0 and "usage: mobivio" in result.stdout


def test_unknown_command():
    result = run_cli("fly")
    assert result.returncode == 2 and "invalid choice" in result.stderr


def test_missing_real_data_fails_under_ci(monkeypatch):
    """`shared()` skips a test whose ../shared/data file is missing, but fails it
    under CI=true (CI has the data: a lost folder must not pass silently)."""
    from .conftest import shared

    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception):
        shared("no/such/file")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI=true"):
        shared("no/such/file")
