"""Helper processes: the environment they start with."""

import os
import shutil
import sys

import pytest

from frontend.process import OPENCV_POOL_ENV, child_context, starting_child


def _environ_of(ctx, tmp_path):
    """The environment a helper process started with (Linux: /proc)."""
    out = tmp_path / "environ"
    with starting_child():
        proc = ctx.Process(target=shutil.copyfile, args=("/proc/self/environ", out))
        proc.start()
    proc.join(timeout=60)
    assert proc.exitcode == 0
    pairs = (kv.split("=", 1) for kv in out.read_bytes().decode().split("\0") if kv)
    return dict(pairs)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_helper_processes_start_with_opencv_pool_asleep(tmp_path):
    """OpenCV reads its pool's spin counts once, as cv2 loads: a helper's interpreter
    must start with them set, and the caller's environment stays as it was."""
    before = dict(os.environ)
    env = _environ_of(child_context(), tmp_path)
    for key, value in OPENCV_POOL_ENV.items():
        assert env.get(key) == value, key
    assert dict(os.environ) == before


def test_starting_child_keeps_the_users_values(monkeypatch):
    key = "OPENCV_THREAD_POOL_ACTIVE_WAIT_WORKER"
    monkeypatch.setenv(key, "500")
    monkeypatch.delenv("OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN", raising=False)
    with starting_child():
        assert os.environ[key] == "500"
        assert os.environ["OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN"] == "0"
    assert os.environ[key] == "500"
    assert "OPENCV_THREAD_POOL_ACTIVE_WAIT_MAIN" not in os.environ
