"""`mobivio compare RUN_DIR SFM_DIR` (or `mobivio compare SEQUENCE`): VIO vs COLMAP vs
GT."""

from __future__ import annotations

import argparse
from pathlib import Path

from frontend.config import from_dict

from ..config import load_pipeline_config
from ..resources import DEFAULT_PIPELINE
from ..sfm import SfmConfig
from .common import check_output_dir, layered_config


def add_compare(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="VIO vs COLMAP vs ground truth -> report",
        description="Given RUN_DIR and SFM_DIR: compare them. Given one SEQUENCE"
        " folder: run "
        "the VIO and the COLMAP baseline first (into OUT/run and OUT/sfm), then"
        " compare.",
    )
    p.add_argument("inputs", type=Path, nargs="+", metavar="RUN_DIR SFM_DIR | SEQUENCE")
    p.add_argument(
        "--out",
        type=Path,
        help="report folder [<RUN_DIR>_vs_sfm or <SEQUENCE>_compare]",
    )
    p.add_argument("--config", type=Path, help="pipeline YAML when running the VIO")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="pipeline override",
    )
    p.add_argument(
        "--sfm-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="SfmConfig override, e.g. --sfm-set frame_step=2",
    )
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.set_defaults(func=run_compare)


def run_compare(args: argparse.Namespace) -> int:
    from frontend.errors import InputError

    from ..compare import compare, write_comparison

    if len(args.inputs) == 1 and (args.inputs[0] / "mav0").is_dir():
        seq_dir = args.inputs[0]
        out = args.out or seq_dir.with_name(seq_dir.name + "_compare")
        check_output_dir(out, args.overwrite)
        run_dir, sfm_dir, report_dir = out / "run", out / "sfm", out / "report"
        _run_both(args, seq_dir, run_dir, sfm_dir)
    elif len(args.inputs) == 2:
        run_dir, sfm_dir = args.inputs
        report_dir = args.out or run_dir.with_name(run_dir.name + "_vs_sfm")
        check_output_dir(report_dir, args.overwrite)
    else:
        raise InputError(
            "compare takes RUN_DIR SFM_DIR, or one SEQUENCE folder (with mav0/)"
        )
    numbers, arrays = compare(run_dir, sfm_dir)
    write_comparison(report_dir, numbers, arrays)
    v, c = numbers["vio"], numbers["colmap"]
    print(
        f"wrote {report_dir}: VIO ATE {v['ate_rmse_m'] * 100:.2f} cm (SE(3), scale"
        " error "
        f"{v['scale_error_percent']:.2f} %), COLMAP ATE {c['ate_rmse_m'] * 100:.2f} cm"
        " (Sim(3)), "
        f"registered {c['registered_percent']:.0f} %, time VIO {v['run_time_s']:.1f} s"
        " vs COLMAP"
        f" {c['run_time_s']:.1f} s"
    )
    return 0


def _run_both(
    args: argparse.Namespace, seq_dir: Path, run_dir: Path, sfm_dir: Path
) -> None:
    from frontend.datasets import load_sequence

    from ..pipeline import run
    from ..run_io import write_run
    from .run import resolve_noise
    from .sfm import sfm_to_folder

    conf = load_pipeline_config(
        [DEFAULT_PIPELINE] + ([args.config] if args.config else []), args.set
    )
    sfm_conf = from_dict(
        SfmConfig, layered_config([], args.sfm_set, set()), where="sfm config"
    )
    seq = load_sequence(seq_dir)
    claim = check_output_dir(run_dir, args.overwrite)  # temporaries beside the run
    result = run(conf, seq, resolve_noise(conf, seq_dir), work_dir=claim.work_dir)
    metrics = write_run(run_dir, conf, seq, result)
    print(
        f"wrote {run_dir}: ATE "
        f"{metrics.get('ate', {}).get('rmse_m', float('nan')) * 100:.2f} cm"
    )
    info = sfm_to_folder(sfm_conf, seq_dir, sfm_dir)
    print(
        f"wrote {sfm_dir}: {info['num_registered']}/{info['num_images']} images"
        " registered"
    )
