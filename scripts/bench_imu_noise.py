"""Time `imu characterize` stages on 1,000,000 samples x 6 axes (figures included).

Uses the real ADIS16405 log from ../shared/data when present, else a synthetic log.

    .venv/bin/python scripts/bench_imu_noise.py [--log PATH]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from frontend.datasets.atomic import atomic_dir
from frontend.datasets.imu_log import read_imu_log
from frontend.imu_noise.characterize import CharacterizeConfig, characterize
from frontend.imu_noise.export import write_outputs
from frontend.imu_noise.figures import write_figures

DEFAULT = (
    Path(__file__).resolve().parents[2]
    / "shared/data/imu_static/adis16405/adis16405_imu1_100Hz.csv.gz"
)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--log", type=Path, default=DEFAULT)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log_path = args.log
        if not log_path.exists():
            rng = np.random.default_rng(0)
            log_path = Path(tmp) / "synthetic.csv"
            data = np.column_stack(
                [np.arange(1_000_000) / 100.0, rng.normal(size=(1_000_000, 6))]
            )
            np.savetxt(
                log_path,
                data,
                delimiter=",",
                header="t,gx,gy,gz,ax,ay,az",
                comments="",
                fmt="%.6g",
            )
        t0 = time.perf_counter()
        log = read_imu_log(log_path)
        t1 = time.perf_counter()
        result = characterize(CharacterizeConfig(), log)
        t2 = time.perf_counter()
        signals = np.hstack([log.samples.gyro, log.samples.accel])
        with atomic_dir(Path(tmp) / "out") as out:
            numbers = write_figures(result, signals, 1000, out / "figures")
            t3 = time.perf_counter()
            write_outputs(out, log, result, numbers, "bench")
        t4 = time.perf_counter()
    print(f"log: {log_path.name}, {len(log.samples)} samples x 6 axes")
    print(
        f"read {t1 - t0:.2f} s | analysis {t2 - t1:.2f} s | figures {t3 - t2:.2f} s | "
        f"exports {t4 - t3:.2f} s | analysis+figures+exports {t4 - t1:.2f} s | total"
        f" {t4 - t0:.2f}"
        " s"
    )


if __name__ == "__main__":
    main()
