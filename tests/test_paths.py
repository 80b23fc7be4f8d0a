"""Names from files never lead outside the folder the user named (`frontend.paths`),
and `experiment` reports failed runs with a non-zero exit."""

from __future__ import annotations

from pathlib import Path

import pytest

from backend.experiments.runner import sequence_dir
from backend.experiments.spec import SequenceSpec
from frontend.errors import InputError
from frontend.paths import checked_name, inside

from .conftest import cli


@pytest.mark.parametrize(
    "name", ["", " ", ".", "..", "../x", "a/b", "/tmp/x", "a\\b", ".hidden", "x\x00"]
)
def test_checked_name_rejects(name):
    with pytest.raises(InputError, match="plain"):
        checked_name(name, "f.yaml: label")


@pytest.mark.parametrize("name", ["V1_01", "tablet_s3", "run-2", "x.png"])
def test_checked_name_accepts(name):
    assert checked_name(name, "f.yaml: label") == name


def test_inside_catches_symlinks(tmp_path: Path):
    """Lexically inside, but a symlink leads out: rejected."""
    root, outside = tmp_path / "root", tmp_path / "outside"
    root.mkdir()
    outside.mkdir()
    (root / "link").symlink_to(outside)
    assert inside(root / "sub" / "x", root, "w") == (root / "sub" / "x").resolve()
    with pytest.raises(InputError, match="outside"):
        inside(root / "link" / "x", root, "w")
    with pytest.raises(InputError, match="outside"):
        inside(root / ".." / "outside", root, "w")


def test_simulated_sequence_folder_symlinked_out(tmp_path: Path):
    """A planted symlink where a simulated sequence would be written is refused."""
    data, outside = tmp_path / "data", tmp_path / "outside"
    outside.mkdir()
    spec = SequenceSpec("tablet_s0", preset="tablet")
    target = sequence_dir(data, spec)
    target.symlink_to(outside, target_is_directory=True)
    with pytest.raises(InputError, match="outside"):
        sequence_dir(data, spec)
    with pytest.raises(InputError, match="plain"):
        sequence_dir(data, SequenceSpec("../../x", preset="tablet"))


def test_experiment_failures_and_planted_symlink(tiny_seq: Path, tmp_path: Path):
    """Runs that fail make `experiment` exit 1 and list them; a symlink planted in
    runs/ is not followed on --resume (the folder it points to stays untouched).

    Fails if the exit code stays 0 ("2 runs (2 failed)") or if the runner writes
    through the symlink.
    """
    exp = tmp_path / "exp.yaml"
    exp.write_text(
        f"name: broken\nsequences: [{{path: {tiny_seq}}}]\n"
        "grid: {start_s: [100, 200]}\n"
    )
    code, out, err = cli(["experiment", str(exp), "--out", "e"], tmp_path)
    assert code == 1, err
    assert "2 runs (2 failed)" in out
    failed = [ln for ln in err.splitlines() if ln.startswith("failed run")]
    assert len(failed) == 2 and all("start_s" in ln for ln in failed), err
    runs = sorted((tmp_path / "e" / "runs").iterdir())
    outside = tmp_path / "outside"
    outside.mkdir()
    runs[0].rename(tmp_path / "moved")
    runs[0].symlink_to(outside, target_is_directory=True)
    code, _, err = cli(["experiment", str(exp), "--out", "e", "--resume"], tmp_path)
    assert code == 2 and "outside" in err, err
    assert list(outside.iterdir()) == []
