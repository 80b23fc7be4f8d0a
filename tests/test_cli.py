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


@pytest.mark.parametrize(
    "argv, forks", [(["-v", "run", "/nonexistent"], True), (["info", "/x"], False)]
)
def test_frontend_fork_server_starts_before_the_commands_import(argv, forks):
    """`run`, `compare` and `experiment` start the frontend's fork server before any
    command module is imported, so its imports overlap with theirs (the first frame
    came 0.5 s into a run otherwise); other commands never start it."""
    import subprocess
    import sys

    code = (
        "import sys, frontend.process as p\n"
        "p.warm_up = lambda: print('warm_up, commands imported:',"
        " 'backend.commands' in sys.modules)\n"
        "from backend.cli import main\n"
        f"sys.exit(main({argv!r}))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2, done.stderr  # the missing folder: a user error
    calls = [ln for ln in done.stdout.splitlines() if ln.startswith("warm_up")]
    if forks:  # first from main, before the commands (again from `run`, harmless)
        assert calls and calls[0].endswith("False"), done.stdout
    else:
        assert not calls, done.stdout
