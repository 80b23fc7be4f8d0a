"""`mobivio view`: a saved .rrd read back with rerun's own reader; without rerun-sdk a
one-line error saying how to install the extra."""

from __future__ import annotations

import subprocess
import sys

import pytest

from .conftest import cli
from .synthetic_run import write_run


def test_view_saves_an_rrd_with_the_run(tiny_seq, tmp_path):
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    run = tmp_path / "run"
    write_run(tiny_seq, run)
    out = tmp_path / "run.rrd"
    code, stdout, err = cli(
        ["view", str(run), "--save", str(out), "--image-step", "5"], tmp_path
    )
    assert code == 0, err
    assert out.is_file() and not list(tmp_path.glob("*.tmp.rrd"))
    verify = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert verify.returncode == 0, verify.stderr  # rerun's own check of the file
    store = RrdReader(str(out)).store()
    entities = {chunk.entity_path for chunk in store.stream()}
    for entity in (
        "/world/estimate",
        "/world/ground_truth",
        "/world/landmarks",
        "/world/body",
        "/world/body/cam0/image",
        "/world/body/cam0/image/tracks",
        "/world/body/cam0/image/tails",
    ):
        assert entity in entities, (entity, sorted(entities))
    code, _, err = cli(["view", str(run), "--save", str(out)], tmp_path)
    assert code == 2 and "--overwrite" in err


def test_without_rerun_one_line_with_the_install_hint(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    for argv in (
        ["view", str(tmp_path)],
        ["run", str(tmp_path), "--view"],  # refused before any work
    ):
        code, _, err = cli(argv, tmp_path)
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1
        assert "pip install 'mobivio[view]'" in err
