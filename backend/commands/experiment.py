"""`mobivio experiment FILE`: a config-driven grid of runs -> results table + plots."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from frontend.datasets.atomic import claim_output
from frontend.errors import InputError

from ..resources import CONFIGS_DIR, experiment_path, sim_preset_path


def add_experiment(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="config-driven grid of runs -> results table + plots",
        description="Run every (sequence x override) combination of an experiment"
        " file "
        f"(see {CONFIGS_DIR / 'experiments'}), locally or on Ray; writes results.csv, "
        "results.md, figures/ and metadata.json.",
    )
    p.add_argument(
        "file", metavar="FILE", help="experiment YAML, or a shipped experiment's name"
    )
    p.add_argument("--out", type=Path, help="experiment folder [experiments/<name>]")
    p.add_argument("--executor", choices=["local", "ray"], default="local")
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="parallel runs (local processes or Ray CPUs) [1]",
    )
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue a previous run of this experiment",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="discard a previous run of this experiment",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="apply the file's `quick:` section (reduced size)",
    )
    p.set_defaults(func=run_experiment_command)


def run_experiment_command(args: argparse.Namespace) -> int:
    from ..experiments.runner import Executor, run_experiment
    from ..experiments.spec import load_experiment

    exp_file = experiment_path(args.file)
    exp = load_experiment(exp_file, quick=args.quick)  # validated before anything runs
    out = args.out or Path("experiments") / exp.name
    if args.jobs < 1:
        raise InputError(f"--jobs {args.jobs}: must be at least 1")
    if args.resume and args.overwrite:
        raise InputError("--resume and --overwrite: choose one (continue or restart)")
    if args.address and Executor(args.executor) is not Executor.RAY:
        raise InputError(f"--address {args.address}: only with --executor ray")
    # the lock only (one writer per experiment); never a folder holding an input
    inputs = [exp_file, *(s.path for s in exp.sequences)]
    inputs += [sim_preset_path(s.preset) for s in exp.sequences if s.preset]
    claim_output(out, overwrite=True, inputs=inputs)
    if out.exists() and any(out.iterdir()):
        if args.overwrite:
            shutil.rmtree(out)
        elif not args.resume:
            raise InputError(
                f"{out}: already exists; pass --resume to continue it or --overwrite"
                " to restart"
            )
        else:
            _check_same_experiment(out, exp.name)
    rows = run_experiment(
        exp, out, Executor(args.executor), args.jobs, args.address, args.resume
    )
    failed = [r for r in rows if r["status"] != "done"]
    print(
        f"wrote {out}: {len(rows)} runs ({len(failed)} failed); see"
        f" {out / 'results.md'}"
    )
    for r in failed:
        error = str(r.get("error", r["status"])).splitlines()[0]
        print(
            f"failed run {r['run_id']} ({r['sequence']}): {error};"
            f" details in {out / 'runs' / r['run_id'] / 'error.json'}",
            file=sys.stderr,
        )
    return 1 if failed else 0


def _check_same_experiment(out: Path, name: str) -> None:
    """--resume continues the experiment a folder holds, not another one."""
    meta = out / "metadata.json"
    try:
        held = json.loads(meta.read_text()).get("experiment")
    except (OSError, ValueError, AttributeError):
        return  # no tables yet (killed before the first): nothing to tell apart
    if held is not None and held != name:
        raise InputError(
            f"{out}: holds experiment {held!r}, not {name!r}; resume it with its own"
            " file, or choose another --out"
        )
