"""Execute an experiment's runs locally (processes) or on a Ray cluster; tabulate."""

from __future__ import annotations

import contextlib
import csv
import hashlib
import importlib.metadata as md
import io
import json
import logging
import multiprocessing
import os
import platform
import shutil
import subprocess
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from tqdm import tqdm

from frontend.config import StrEnum, from_dict
from frontend.datasets import is_sequence
from frontend.datasets.atomic import (
    claim_output,
    json_text,
    release,
    write_text_atomic,
)
from frontend.errors import InputError, MissingInputError
from frontend.paths import checked_name, inside
from frontend.process import die_with_parent, patched, warm_up

from ..config import PipelineConfig
from ..stages import run_and_compare, run_sequence, simulate_sequence
from .spec import Experiment, RunSpec, SequenceSpec, dotted_to_nested

logger = logging.getLogger(__name__)


_MATH_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class Executor(StrEnum):
    LOCAL = "local"
    RAY = "ray"


def sequence_dir(data_dir: Path, seq: SequenceSpec) -> Path:
    if seq.path is not None:
        return seq.path
    name = f"{checked_name(seq.label, 'sequence label')}_"
    name += hashlib.sha1(seq.key().encode()).hexdigest()[:8]
    data_dir.mkdir(parents=True, exist_ok=True)
    return inside(data_dir / name, data_dir, f"sequence {seq.label}")


def prepare_sequences(exp: Experiment, data_dir: Path) -> dict[str, Path]:
    """Simulate every preset sequence that is not there yet (atomic, resumable)."""
    out = {}
    for seq in exp.sequences:
        path = sequence_dir(data_dir, seq)
        out[seq.key()] = path
        if seq.path is not None or is_sequence(path):
            continue
        logger.info("simulating %s into %s", seq.label, path)
        given = (f"sequence {seq.label}", dotted_to_nested(seq.overrides))
        simulate_sequence(path, seq.preset or "tablet", given, seed=seq.seed)
    return out


def num_cpus(run: RunSpec) -> int:
    """CPUs one run really keeps busy: the smoother, plus the frontend process."""
    return 2 if run.config.get("parallel_frontend", True) else 1


def execute_run(run: RunSpec, seq_dir: str, run_dir: str) -> dict[str, Any]:
    """One run in a worker process; failures are recorded, never raised.

    Paths are absolute and must be visible to the worker: on a Ray cluster the
    experiment folder (and any sequence folder) must be on a file system every node
    mounts at the same path.
    """
    start = time.perf_counter()
    out = Path(run_dir)
    try:
        if not Path(seq_dir).exists():
            raise MissingInputError(
                f"{seq_dir}: not visible on this worker ({platform.node()}); on a Ray"
                " cluster put the experiment folder on a file system every node"
                " mounts at the same path"
            )
        conf = from_dict(PipelineConfig, run.config)
        claim = claim_output(out, overwrite=True)  # temporaries beside the run
        try:
            if run.with_sfm:
                vio, _, comparison = run_and_compare(
                    seq_dir, out, conf, run.sfm_config, work_dir=claim.work_dir
                )
                metrics = vio.metrics.to_json()
                metrics.update(_comparison_metrics(comparison.numbers))
            else:
                vio = run_sequence(seq_dir, conf, work_dir=claim.work_dir)
                vio.write(out)
                metrics = vio.metrics.to_json()
        finally:
            release(claim)
        metrics["wall_s"] = time.perf_counter() - start
        done = {"status": "done", "metrics": metrics, "executed_on": _worker_label()}
        write_text_atomic(out / "result.json", json_text(done))
        return {"status": "done", "metrics": metrics}
    except Exception as exc:  # one failed run must not stop the others: record it
        out.mkdir(parents=True, exist_ok=True)
        info = {
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }
        write_text_atomic(out / "error.json", json.dumps(info, indent=1))
        return info


def _worker_label() -> str:
    """Where a run executed: its Ray node id on a cluster, else the host name."""
    if "ray" in sys.modules:
        import ray

        if ray.is_initialized():
            return str(ray.get_runtime_context().get_node_id())
    return platform.node()


def _comparison_metrics(numbers: dict[str, Any]) -> dict[str, Any]:
    keys = ("ate_rmse_m", "sim3_scale", "registered_percent", "run_time_s")
    return {
        "colmap": {k: numbers["colmap"][k] for k in keys},
        "vio_vs_colmap": {
            "vio_ate_rmse_m": numbers["vio"]["ate_rmse_m"],
            "vio_scale_error_percent": numbers["vio"]["scale_error_percent"],
            "time_ratio": numbers["run_time_ratio_colmap_over_vio"],
        },
    }


def is_done(run_dir: Path) -> bool:
    return (run_dir / "result.json").is_file()


def _ray_run(runs: list[tuple[RunSpec, str, str]], address: str | None, jobs: int):
    try:
        import ray
    except ImportError:
        raise InputError(
            "--executor ray needs Ray: pip install 'mobivio[ray]'"
        ) from None
    if not ray.is_initialized():
        ray.init(
            # "local": a new instance even when a cluster runs on this machine (its
            # address only when the user names it)
            address=address or "local",
            num_cpus=None if address else jobs * max(num_cpus(r[0]) for r in runs),
            include_dashboard=False,
            log_to_driver=False,
            ignore_reinit_error=True,
            # one BLAS thread per process, as the local executor: equal numbers
            runtime_env={"env_vars": dict.fromkeys(_MATH_THREAD_VARS, "1")},
        )
    task = ray.remote(execute_run)
    pending = {task.options(num_cpus=num_cpus(r[0])).remote(*r): r for r in runs}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            r = pending.pop(ref)
            yield r, ray.get(ref)


def _one_math_thread_per_process() -> contextlib.AbstractContextManager[None]:
    """Environment for worker processes: one BLAS/OpenMP thread each (as on Ray), so
    `jobs` runs share the cores without oversubscription and the numbers equal Ray's
    to the last digit (threaded BLAS reorders sums). Values set by the user stay."""
    unset = {k: "1" for k in _MATH_THREAD_VARS if k not in os.environ}
    return patched(os.environ, unset)


def _worker_started(parent_pid: int) -> None:
    die_with_parent(parent_pid)  # no orphan workers after kill -9
    warm_up()  # each run's frontend is forked from the worker's fork server


def _local_run(runs: list[tuple[RunSpec, str, str]], jobs: int):
    if jobs <= 1:
        for r in runs:
            yield r, execute_run(*r)
        return
    spawn = multiprocessing.get_context("spawn")  # fresh interpreters see the env
    with (
        _one_math_thread_per_process(),
        ProcessPoolExecutor(
            max_workers=jobs,
            mp_context=spawn,
            initializer=_worker_started,
            initargs=(os.getpid(),),
        ) as pool,
    ):
        futures = {pool.submit(execute_run, *r): r for r in runs}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()


def run_experiment(
    exp: Experiment,
    out_dir: Path,
    executor: Executor = Executor.LOCAL,
    jobs: int = 1,
    address: str | None = None,
    resume: bool = False,
) -> list[dict[str, Any]]:
    """Run what is not finished yet, then write the tables and plots."""
    out_dir = out_dir.resolve()  # workers may not share the driver's working dir
    out_dir.mkdir(parents=True, exist_ok=True)
    runs_dir = out_dir / "runs"
    runs_dir.mkdir(exist_ok=True)
    for stale in runs_dir.rglob(".*.tmp-*"):  # half-written folders of a killed runner
        shutil.rmtree(stale, ignore_errors=True)
    if not (out_dir / "metadata.json").exists():  # whose folder this is, from the
        # start (--resume checks it); rewritten with the results at the end
        write_text_atomic(
            out_dir / "metadata.json", json.dumps(metadata(exp), indent=1)
        )
    seq_dirs = prepare_sequences(exp, out_dir / "data")
    todo = []
    for r in exp.runs:
        run_dir = inside(runs_dir / r.run_id, runs_dir, f"run {r.run_id}")
        if is_done(run_dir):
            continue
        shutil.rmtree(run_dir, ignore_errors=True)  # unfinished: redo from scratch
        write_text_atomic_mk(run_dir / "config.yaml", json.dumps(r.config))
        todo.append((r, str(seq_dirs[r.sequence.key()]), str(run_dir)))
    logger.info(
        "%d runs, %d already finished", len(exp.runs), len(exp.runs) - len(todo)
    )
    stream = (
        _ray_run(todo, address, jobs)
        if executor is Executor.RAY
        else _local_run(todo, jobs)
    )
    for (r, _, _), res in tqdm(
        stream, total=len(todo), desc="runs", unit="run", disable=None
    ):
        if res["status"] != "done":
            logger.warning(
                "run %s (%s, %s) failed: %s",
                r.run_id,
                r.sequence.label,
                r.overrides,
                res["error"],
            )
    rows = collect(exp, runs_dir)
    write_results(exp, out_dir, rows)
    return rows


def write_text_atomic_mk(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, text)


def _get(d: dict[str, Any], dotted: str) -> Any:
    node: Any = d
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def collect(exp: Experiment, runs_dir: Path) -> list[dict[str, Any]]:
    rows = []
    for r in exp.runs:
        row: dict[str, Any] = {
            "run_id": r.run_id,
            "sequence": r.sequence.label,
            **r.overrides,
        }
        result = runs_dir / r.run_id / "result.json"
        error = runs_dir / r.run_id / "error.json"
        if result.is_file():
            m = json.loads(result.read_text())["metrics"]
            row.update({k: _get(m, k) for k in exp.metrics})
            row["status"] = "done"
        else:
            row["status"] = "failed" if error.is_file() else "missing"
            if error.is_file():
                row["error"] = json.loads(error.read_text())["error"]
        rows.append(row)
    return rows


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "" if v is None else str(v)


def write_results(exp: Experiment, out_dir: Path, rows: list[dict[str, Any]]) -> None:
    from .plots import plot_results

    columns = ["run_id", "sequence", *exp.swept, *exp.metrics, "status", "error"]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, columns, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(out_dir / "results.csv", buf.getvalue())
    shown = [
        c
        for c in columns
        if c != "run_id" and any(r.get(c) not in (None, "") for r in rows)
    ]
    lines = [
        f"# Experiment: {exp.name}",
        "",
        f"Source: `{exp.path}`; {len(rows)} runs.",
        "",
        "| " + " | ".join(shown) + " |",
        "| " + " | ".join("---" for _ in shown) + " |",
    ]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in shown) + " |" for r in rows]
    figures = plot_results(exp, rows, out_dir / "figures")
    lines += [""] + [f"![{f}](figures/{f})\n" for f in figures]
    write_text_atomic(out_dir / "results.md", "\n".join(lines) + "\n")
    write_text_atomic(out_dir / "metadata.json", json.dumps(metadata(exp), indent=1))


def metadata(exp: Experiment) -> dict[str, Any]:
    versions = {}
    for pkg in (
        "mobivio",
        "gtsam",
        "numpy",
        "opencv-python-headless",
        "pycolmap",
        "open3d-cpu",
        "open3d",
        "evo",
        "scipy",
        "ray",
    ):
        with contextlib.suppress(md.PackageNotFoundError):
            versions[pkg] = md.version(pkg)
    try:
        commit = (
            subprocess.run(
                ["git", "rev-parse", "HEAD"],
                capture_output=True,
                text=True,
                cwd=Path(__file__).parent,
                timeout=5,
            ).stdout.strip()
            or None
        )
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {
        "experiment": exp.name,
        "file": str(exp.path),
        "git_commit": commit,
        "versions": versions,
        "python": sys.version.split()[0],
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "seeds": {s.label: s.seed for s in exp.sequences},
        "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
