"""`noise.adapt` against a mis-stated `sensor.yaml` (issue 41's simulated check).

Simulates tablet sequences (preset `tablet`, 20 s, seeds given), writes copies whose
`imu0/sensor.yaml` states the noise (white and random walks) times each factor
(images linked, not copied; the simulation's `device.yaml` left out, so the noise
comes from `sensor.yaml` as in a user's recording; it states the per-axis RMS), and
runs `mobivio run` on each with the stated noise and
with `--set noise.adapt=true`. Prints the ATE (SE(3), cm) per seed and factor, and
each run's ratio to the run given the true noise (factor 1, not adapted): the issue
asks the adaptive run to end within 10 % of it. Accuracy only, not a timing.

    python scripts/bench_noise_adapt.py --work out/bench_noise_adapt --seeds 0 1 2 3 4
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

from frontend.datasets.euroc import asl_dir

FIELDS = (
    "gyroscope_noise_density",
    "gyroscope_random_walk",
    "accelerometer_noise_density",
    "accelerometer_random_walk",
)


def mobivio(*args: str) -> None:
    cmd = [sys.executable, "-m", "backend.cli", *args]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")


def scaled_copy(seq: Path, out: Path, factor: float) -> Path:
    """`seq` with its sensor.yaml's noise times `factor` (everything else linked)."""
    if out.exists():
        return out
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(seq, tmp, copy_function=lambda s, d: Path(d).symlink_to(s))
    yaml = asl_dir(tmp) / "imu0" / "sensor.yaml"
    text = yaml.resolve().read_text()
    yaml.unlink()
    pattern = rf"^({'|'.join(FIELDS)}):\s*([-+0-9.eE]+)"

    def scale(m: re.Match) -> str:
        return f"{m.group(1)}: {float(m.group(2)) * factor:.6g}"

    yaml.write_text(re.sub(pattern, scale, text, flags=re.MULTILINE))
    # the simulation's own device.yaml states the truth and a reader prefers it: a
    # user's recording has only sensor.yaml
    (tmp / "device.yaml").unlink()
    tmp.rename(out)
    return out


def ate_cm(run_dir: Path) -> tuple[float, int]:
    m = json.loads((run_dir / "metrics.json").read_text())
    return 100 * m["ate"]["rmse_m"], m["num_segments"]


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--work", type=Path, default=Path("out/bench_noise_adapt"))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--factors", type=float, nargs="+", default=[0.3, 1.0, 3.0, 10.0])
    p.add_argument("--duration", type=float, default=20.0)
    args = p.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    print("seed factor  stated cm (ratio)  adapted cm (ratio)  segments")
    worst = 0.0
    for seed in args.seeds:
        seq = args.work / f"tablet_s{seed}"
        if not asl_dir(seq).exists():
            mobivio(
                "simulate", str(seq), "--preset", "tablet", "--seed", str(seed),
                "--set", f"duration_s={args.duration}", "--overwrite",
            )  # fmt: skip
        results = {}
        for factor in args.factors:
            copy = scaled_copy(seq, args.work / f"tablet_s{seed}_x{factor:g}", factor)
            for adapt in (False, True):
                out = (
                    args.work
                    / f"run_s{seed}_x{factor:g}_{'adapt' if adapt else 'stated'}"
                )
                if not (out / "metrics.json").exists():
                    mobivio(
                        "run", str(copy), "--out", str(out), "--overwrite",
                        "--set", f"noise.adapt={'true' if adapt else 'false'}",
                    )  # fmt: skip
                results[factor, adapt] = ate_cm(out)
        truth = results[1.0, False][0] if (1.0, False) in results else float("nan")
        for factor in args.factors:
            (s, ns), (a, na) = results[factor, False], results[factor, True]
            worst = max(worst, a / truth)
            print(
                f"{seed:4d} {factor:6g}  {s:8.3f} ({s / truth:4.2f})"
                f"  {a:9.3f} ({a / truth:4.2f})      {ns} / {na}"
            )
    print(f"largest adapted / true-noise ATE: {worst:.2f} (issue: within 1.10)")


if __name__ == "__main__":
    main()
