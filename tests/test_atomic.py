"""Output folders under faults: kill -9 and SIGTERM during `run`, a full disk, two
writers at once, a folder that appears while a run writes."""

from __future__ import annotations

import errno
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from frontend.datasets.atomic import (
    OutputBusyError,
    atomic_dir,
    claim_output,
    release,
)
from frontend.errors import InputError

from .conftest import ROOT, cli


def _children(pid: int) -> list[int]:
    """Direct children of `pid` (Linux /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _descendants(pid: int) -> list[int]:
    """Children of `pid`, their children and so on: a forked frontend is the fork
    server's child."""
    out, todo = [], [pid]
    while todo:
        kids = _children(todo.pop())
        out += kids
        todo += kids
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start_run(seq: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "backend.cli", "run", str(seq), "--out", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_frontend(proc: subprocess.Popen, out: Path, timeout_s: float = 120):
    """The frontend child's pid, once it is running and its temporaries exist."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        assert proc.poll() is None, proc.communicate()
        # the spill folder exists once run_frontend has started (the child has set
        # its parent-death signal: before that it only imports modules, and exits
        # on its own once they are imported if its parent is gone)
        work = list(out.parent.glob(f".{out.name}.tmp-*/work/mobivio-tracks-*/*.rows"))
        kids = [k for k in _descendants(proc.pid) if _alive(k)]  # after: it exists
        if kids and work:
            return kids
        time.sleep(0.01)  # a short sequence tracks for only ~0.1-0.2 s on a fast host
    raise AssertionError("the frontend did not start")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_run_leaves_no_orphan_and_reruns(sig, tiny_seq: Path, tmp_path: Path):
    """kill -9 / SIGTERM of `run` while the frontend works: its child is gone within
    5 s, temporaries were inside the output's staging folder (none in /tmp), and a
    rerun (same command, no --overwrite) cleans them and succeeds.

    Fails without the parent-death watch (the child is orphaned, blocked on its full
    queue, and keeps the fork server it came from) and with the track table back in
    the system temporary folder.
    """
    out = tmp_path / "run"
    proc = _start_run(tiny_seq, out)
    kids = _wait_for_frontend(proc, out)
    proc.send_signal(sig)
    proc.wait(timeout=30)
    t_end = time.monotonic() + 5
    while any(_alive(k) for k in kids) and time.monotonic() < t_end:
        time.sleep(0.1)
    assert not any(_alive(k) for k in kids), "frontend process orphaned"
    assert not out.exists()
    if sig == signal.SIGTERM:  # unwound: nothing left at all
        assert sorted(p.name for p in tmp_path.iterdir()) == []
    code, _, err = cli(["run", str(tiny_seq), "--out", str(out)], tmp_path)
    assert code == 0, err
    assert (out / "metrics.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_two_writers_one_output(tiny_seq: Path, tmp_path: Path):
    """A second `run` on an output being written fails at once (exit 2, names the
    holder); the first finishes. Without the lock both exit 0 and one result is
    silently lost."""
    out = tmp_path / "run"
    first = _start_run(tiny_seq, out)
    _wait_for_frontend(first, out)
    code, _, err = cli(["run", str(tiny_seq), "--out", str(out)], tmp_path)
    assert code == 2 and f"pid {first.pid}" in err, err
    stdout, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    assert (out / "metrics.json").is_file()
    code, _, err = cli(["run", str(tiny_seq), "--out", str(out)], tmp_path)
    assert code == 2 and "already exists" in err


def test_folder_appearing_meanwhile_is_not_replaced(tmp_path: Path):
    """Without --overwrite a folder that appears after the claim survives, and the new
    result is kept beside it (named in the error)."""
    out = tmp_path / "out"
    claim = claim_output(out, overwrite=False)
    try:
        with pytest.raises(InputError, match="appeared"), atomic_dir(out) as tmp:
            (tmp / "result.txt").write_text("new")
            out.mkdir()
            (out / "theirs.txt").write_text("theirs")
    finally:
        release(claim)
    assert (out / "theirs.txt").read_text() == "theirs"
    kept = out.with_name(f"out.new-{os.getpid()}")
    assert (kept / "result.txt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", kept.name]


def test_second_claim_in_another_process_is_refused(tmp_path: Path):
    """The lock holds across processes (flock), and is gone after release."""
    out = tmp_path / "out"
    claim = claim_output(out, overwrite=False)
    code = (
        "import sys; from frontend.datasets.atomic import claim_output\n"
        f"claim_output({str(out)!r}, overwrite=False)\n"
    )
    probe = [sys.executable, "-c", code]
    busy = subprocess.run(probe, cwd=ROOT, capture_output=True, text=True)
    assert busy.returncode != 0 and "OutputBusyError" in busy.stderr
    release(claim)
    free = subprocess.run(probe, cwd=ROOT, capture_output=True, text=True)
    assert free.returncode == 0, free.stderr
    assert list(tmp_path.iterdir()) == []
    assert issubclass(OutputBusyError, InputError)


def test_full_disk_leaves_nothing(tiny_seq: Path, tmp_path: Path, monkeypatch):
    """ENOSPC while writing the track table: one line naming the path and the cause,
    exit 1, no partial folder or staging left."""
    from frontend.types import Tracks

    def full(self, path):  # a partial file, then the disk is full
        Path(path).write_bytes(b"PK\x03\x04partial")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(Tracks, "save", full)
    out = tmp_path / "tracks"
    code, _, err = cli(["track", str(tiny_seq), "--out", str(out)], tmp_path)
    lines = err.strip().splitlines()
    assert code == 1 and "Traceback" not in err
    assert "No space left on device" in lines[-1] and "tracks.npz" in lines[-1]
    assert list(tmp_path.iterdir()) == []


def test_stale_staging_removed_and_reported(tmp_path: Path, caplog):
    """A staging folder of a killed writer is removed by the next claim, with a
    warning."""
    out = tmp_path / "out"
    stale = tmp_path / ".out.tmp-999999"
    (stale / "work").mkdir(parents=True)
    claim = claim_output(out, overwrite=False)
    release(claim)
    assert not stale.exists()
    assert "killed run" in caplog.text


def test_killed_experiment_resumes_without_loss(tiny_seq: Path, tmp_path: Path):
    """kill -9 of `experiment` while its second run is tracking: no orphan after 5 s;
    `--resume` keeps the finished run (not redone), redoes the killed one and leaves
    no staging folder or lock behind.

    Fails if the resume recomputes the finished run or a killed run's staging folder
    survives it.
    """
    exp = tmp_path / "exp.yaml"
    exp.write_text(
        f"name: k\nsequences: [{{path: {tiny_seq}}}]\n"
        "grid: {zupt.enabled: [true, false]}\n"
    )
    runs = tmp_path / "e" / "runs"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "backend.cli",
            "experiment",
            str(exp),
            "--out",
            str(tmp_path / "e"),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t_end = time.monotonic() + 300
    while time.monotonic() < t_end:
        assert proc.poll() is None, proc.communicate()
        done = list(runs.glob("*/result.json"))
        tracking = list(runs.glob(".*.tmp-*/work/mobivio-tracks-*/*.rows"))
        kids = [k for k in _descendants(proc.pid) if _alive(k)]
        if done and tracking and kids:
            break
        time.sleep(0.01)  # the tiny sequence tracks for ~0.1-0.2 s on a fast host
    else:
        raise AssertionError("the second run did not start")
    finished = done[0].stat().st_mtime_ns
    proc.kill()
    proc.wait(timeout=30)
    t_end = time.monotonic() + 5
    while any(_alive(k) for k in kids) and time.monotonic() < t_end:
        time.sleep(0.1)
    assert not any(_alive(k) for k in kids), "orphaned child"
    code, out, err = cli(
        ["experiment", str(exp), "--out", str(tmp_path / "e"), "--resume"], tmp_path
    )
    assert code == 0, err
    assert "2 runs (0 failed)" in out
    assert done[0].stat().st_mtime_ns == finished
    assert len(list(runs.glob("*/result.json"))) == 2
    assert [p.name for p in runs.iterdir() if p.name.startswith(".")] == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc")
def test_killed_run_leaves_no_multiprocessing_folder(
    tiny_seq: Path, tmp_path: Path, request: pytest.FixtureRequest
):
    """kill -9 of `run` skips multiprocessing's own clean-up of its `pymp-*` folder
    (the fork server's socket; CPython `multiprocessing/util.py` `get_temp_dir`
    removes it only at a normal exit). mobivio marks its own and the next start
    removes those whose owner is gone: after the kill and a rerun, the TMPDIR the
    run was given holds no pymp-* (a folder of another, living program is kept).

    Fails before: the killed run's pymp-* stays in TMPDIR for ever.
    """
    # a short TMPDIR: multiprocessing's socket path below it must fit AF_UNIX's 108
    # bytes, which pytest's own folders leave no room for once numbered past 99
    tmp = Path(
        tempfile.mkdtemp(prefix="mv", dir="/tmp" if Path("/tmp").is_dir() else None)
    )
    request.addfinalizer(lambda: shutil.rmtree(tmp, ignore_errors=True))
    (tmp / "pymp-other").mkdir()  # not mobivio's: never touched
    env = {**os.environ, "TMPDIR": str(tmp)}
    out = tmp_path / "work" / "run"
    argv = [sys.executable, "-m", "backend.cli", "run", str(tiny_seq), "--out"]
    proc = subprocess.Popen(
        [*argv, str(out)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    kids = _wait_for_frontend(proc, out)
    assert [p.name for p in tmp.glob("pymp-*") if p.name != "pymp-other"]
    proc.kill()
    proc.wait(timeout=30)
    t_end = time.monotonic() + 5
    while any(_alive(k) for k in kids) and time.monotonic() < t_end:
        time.sleep(0.1)
    left = sorted(p.name for p in tmp.glob("pymp-*"))
    assert len(left) == 2, left  # the killed run's, and the other program's
    rerun = subprocess.run(
        [*argv, str(out)], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert rerun.returncode == 0, rerun.stderr
    assert sorted(p.name for p in tmp.glob("pymp-*")) == ["pymp-other"]
