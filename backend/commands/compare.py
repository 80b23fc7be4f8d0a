"""`mobivio compare RUN_DIR SFM_DIR` (or `mobivio compare SEQUENCE`): VIO vs COLMAP vs
GT."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import add_config_options, add_set_option, check_output_dir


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
    add_config_options(
        p,
        "PipelineConfig",
        overwrite_help=None,
        config_help="pipeline YAML when running the VIO",
        set_help="pipeline override",
    )
    add_set_option(p, "--sfm-set", "SfmConfig override, e.g. --sfm-set frame_step=2")
    p.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    p.set_defaults(func=run_compare)


def run_compare(args: argparse.Namespace) -> int:
    from frontend.datasets import is_sequence
    from frontend.errors import InputError
    from frontend.process import warm_up

    if len(args.inputs) == 1 and is_sequence(args.inputs[0]):
        warm_up()  # a VIO run follows: its frontend's fork server starts now

    from ..stages import compare_runs, run_and_compare

    if len(args.inputs) == 1 and is_sequence(args.inputs[0]):
        seq_dir = args.inputs[0]
        out = args.out or seq_dir.with_name(seq_dir.name + "_compare")
        claim = check_output_dir(  # temporaries beside it
            out, args.overwrite, [seq_dir, args.config]
        )
        run, sfm, comparison = run_and_compare(
            seq_dir, out, args.config, None, args.set, args.sfm_set, claim.work_dir
        )
        report_dir = out / "report"
        ate = run.metrics.ate
        ate_text = "no ground truth"
        if ate is not None and ate.rmse_m is not None:
            ate_text = f"ATE {ate.rmse_m * 100:.2f} cm"
        elif ate is not None:
            ate_text = f"ATE undefined ({ate.undefined_reason})"
        print(f"wrote {out / 'run'}: {ate_text}")
        info = sfm.info
        print(
            f"wrote {out / 'sfm'}: {info['num_registered']}/{info['num_images']}"
            " images registered"
        )
    elif len(args.inputs) == 2:
        run_dir, sfm_dir = args.inputs
        given = [o for o, v in (("--config", args.config), ("--set", args.set),
                                 ("--sfm-set", args.sfm_set)) if v]  # fmt: skip
        if given:
            raise InputError(
                f"{' and '.join(given)}: only used when compare runs the VIO and"
                " COLMAP (one SEQUENCE argument); RUN_DIR SFM_DIR are compared as"
                " they are"
            )
        report_dir = args.out or run_dir.with_name(run_dir.name + "_vs_sfm")
        check_output_dir(report_dir, args.overwrite, [run_dir, sfm_dir])
        comparison = compare_runs(run_dir, sfm_dir)
        comparison.write(report_dir)
    else:
        raise InputError(
            "compare takes RUN_DIR SFM_DIR, or one SEQUENCE folder (e.g. EuRoC ASL)"
        )
    gyro = comparison.gyro
    print(gyro.report_line or f"gyro check: {gyro.reason}")
    print(comparison.summary_line(report_dir))
    return 0
