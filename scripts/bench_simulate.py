"""Time `mobivio simulate` for a preset (default: the 20 s tablet sequence).

.venv/bin/python scripts/bench_simulate.py [--preset tablet] [--set duration_s=20]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", default="tablet")
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            "-m",
            "backend.cli",
            "simulate",
            str(Path(tmp) / "seq"),
            "--preset",
            args.preset,
        ]
        for item in args.set:
            cmd += ["--set", item]
        start = time.perf_counter()
        subprocess.run(cmd, check=True)
        elapsed = time.perf_counter() - start
        size_mb = (
            sum(p.stat().st_size for p in Path(tmp).rglob("*") if p.is_file()) / 1e6
        )
    print(
        f"preset {args.preset}: {elapsed:.1f} s wall (including start-up),"
        f" {size_mb:.0f} MB written"
    )


if __name__ == "__main__":
    main()
