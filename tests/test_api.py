"""The public Python API: same results as the CLI, usable from any kind of caller."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from frontend.datasets.tum import read_tum

from .conftest import ROOT, run_cli, shared

SHORT = "max_duration_s=1.5"  # enough to initialize and track; keeps these tests short


def test_python_api_equals_cli(sim_stereo_seq, tmp_path):
    """`run_sequence(path)` gives the CLI's trajectory (one source of defaults).

    The CLI with a different default (250 features, what the frontend alone uses)
    gives another trajectory, so equality is not an accident of insensitive output:
    a CLI that layered a preset the API lacks fails this test.
    """
    from backend import run_sequence

    cli = run_cli("run", str(sim_stereo_seq), "--out", str(tmp_path / "cli"))
    assert cli.returncode == 0, cli.stderr
    api = run_sequence(sim_stereo_seq)
    api.write(tmp_path / "api")
    a = read_tum(tmp_path / "cli" / "trajectory.txt")
    b = read_tum(tmp_path / "api" / "trajectory.txt")
    np.testing.assert_array_equal(a.timestamps, b.timestamps)
    np.testing.assert_allclose(a.world_from_body, b.world_from_body, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        api.trajectory.world_from_body, b.world_from_body, atol=1e-12
    )
    ate = api.metrics.ate
    assert ate is not None and ate.rmse_m is not None
    assert ate.rmse_m < 0.01 * ate.path_length_m
    # the README's and older scripts' mapping access still reads the same value
    assert api.metrics["ate"]["rmse_m"] == ate.rmse_m
    with pytest.raises(KeyError):
        api.metrics["no_such_metric"]
    other = run_cli(
        "run",
        str(sim_stereo_seq),
        "--out",
        str(tmp_path / "cli250"),
        "--set",
        "frontend.detector.max_features=250",
    )
    assert other.returncode == 0, other.stderr
    c = read_tum(tmp_path / "cli250" / "trajectory.txt")
    assert np.abs(c.positions - a.positions).max() > 1e-6


CALL = """
from backend import run_sequence
run = run_sequence({seq!r}, overrides=[{short!r}])
print("keyframes", run.metrics.num_keyframes)
"""


@pytest.mark.parametrize("how", ["stdin", "unguarded_script"])
def test_callable_from_stdin_and_unguarded_script(sim_stereo_seq, tmp_path, how):
    """`python -` and a script without a `__main__` guard both run the parallel
    frontend. Without the main-module hiding in frontend/process.py, the spawned
    frontend re-runs the caller (stdin: no such file; script: recursion) and dies."""
    code = textwrap.dedent(CALL.format(seq=str(sim_stereo_seq), short=SHORT))
    if how == "stdin":
        cmd, stdin = [sys.executable, "-"], code
    else:
        script = tmp_path / "user_script.py"
        script.write_text(code)
        cmd, stdin = [sys.executable, str(script)], None
    result = subprocess.run(
        cmd, input=stdin, capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.count("keyframes") == 1  # the script ran once, not twice
    assert int(result.stdout.split()[-1]) >= 2


def test_eval_stage_writes_the_cli_json(tmp_path):
    """`evaluate_trajectories` (the stage `mobivio eval` calls) writes the same
    bytes as `mobivio eval --json`, and its ATE is evo's: the APE that evo itself
    saved in 2018 for these files (SE(3) alignment, `orb_ape` stats)."""
    from backend import evaluate_trajectories

    data = shared("trajectories/evo")
    gt, est = data / "KITTI_00_gt.txt", data / "KITTI_00_ORB.txt"
    cli = run_cli("eval", str(gt), str(est), "--json", str(tmp_path / "cli.json"))
    assert cli.returncode == 0, cli.stderr
    api = evaluate_trajectories(gt, est).write_json(tmp_path / "api.json")
    assert api.read_bytes() == (tmp_path / "cli.json").read_bytes()
    saved = json.loads((data / "res_files" / "orb_ape" / "stats.json").read_text())
    numbers = json.loads(api.read_text())["ate_translation_m"]
    assert numbers["rmse"] == pytest.approx(saved["rmse"], rel=1e-6)
    assert numbers["max"] == pytest.approx(saved["max"], rel=1e-6)


def test_config_object_and_file_and_overrides(tmp_path):
    """A config object, a YAML file and --set strings layer in that order."""
    from backend import PipelineConfig
    from backend.stages import pipeline_config

    assert pipeline_config() == PipelineConfig()
    assert PipelineConfig().frontend.detector.max_features == 180
    (tmp_path / "c.yaml").write_text("smoother: {lag_s: 2.5}\n")
    conf = pipeline_config(tmp_path / "c.yaml", ["frontend.klt.levels=2"])
    assert conf.smoother.lag_s == 2.5 and conf.frontend.klt.levels == 2
    # a partial frontend mapping keeps the pipeline's frontend defaults
    assert conf.frontend.detector.max_features == 180
    again = pipeline_config(conf, ["smoother.lag_s=4"])
    assert again.smoother.lag_s == 4 and again.frontend.klt.levels == 2


def test_presets_found_through_importlib(tmp_path):
    """Presets resolve through the installed `mobivio_configs` package, from any
    working directory."""
    code = (
        "from backend.resources import CONFIGS_DIR, presets, sim_preset_path;"
        "print(CONFIGS_DIR); print(sim_preset_path('tablet')); print(presets('sim'))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[1].endswith("sim/tablet.yaml") and "tablet" in lines[2]
    import importlib.resources

    assert str(importlib.resources.files("mobivio_configs")) == lines[0]
    assert (ROOT / "configs" / "sim" / "tablet.yaml").is_file()
