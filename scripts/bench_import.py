"""Import benchmark (issue 15): a large ROS bag imports in constant memory.

Writes a bag of the given size (IMU at 200 Hz, mono8 752x480 images at 20 Hz, a
blurred-blob scene with sensor noise drifting across the frame), then runs `mobivio
import` on it in a child process and prints the bag size, write and import times and
the import's peak resident memory (`resource.getrusage`, the child's own ru_maxrss).
Several sizes in one call show whether memory grows with the bag:

    .venv/bin/python scripts/bench_import.py --size-gb 0.1 0.5 [--storage mcap]
    .venv/bin/python scripts/bench_import.py --size-gb 2      # the issue's 2 GB bag

Bags and imports go to --work (default: a temporary folder, removed afterwards).
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

WIDTH, HEIGHT, CAM_HZ, IMU_HZ = 752, 480, 20, 200


def write_bag(path: Path, size_gb: float, storage: str) -> tuple[int, float]:
    """(number of frames, seconds) for a bag of about `size_gb`."""
    from frontend.datasets.bag_write import BagWriter

    num_frames = max(2, int(size_gb * 1e9 / (WIDTH * HEIGHT)))
    import cv2

    rng = np.random.default_rng(0)
    # a camera-like scene: blurred blobs plus sensor noise (pure noise would make
    # PNG encoding, and so the import, several times slower than real images)
    blobs = cv2.GaussianBlur(rng.random((HEIGHT, 2 * WIDTH)), (0, 0), 4)
    blobs = (blobs - blobs.min()) / (blobs.max() - blobs.min()) * 230
    texture = np.clip(blobs + rng.normal(0, 2, blobs.shape), 0, 255).astype(np.uint8)
    start = time.perf_counter()
    t0 = 1_700_000_000_000_000_000
    with BagWriter(path, storage) as bag:
        for k in range(num_frames * IMU_HZ // CAM_HZ):
            ns = t0 + k * (1_000_000_000 // IMU_HZ)
            bag.imu("/imu0", ns, rng.normal(0, 0.01, 3), np.array([0.0, 0.0, 9.81]))
            if k % (IMU_HZ // CAM_HZ) == 0:
                shift = (k // (IMU_HZ // CAM_HZ)) % WIDTH
                bag.image("/cam0/image_raw", ns, texture[:, shift : shift + WIDTH])
    return num_frames, time.perf_counter() - start


def camchain(path: Path) -> Path:
    from frontend.datasets.kalibr import camchain_text
    from frontend.types import CameraCalibration, CameraModel

    model = CameraModel.from_intrinsics(WIDTH, HEIGHT, [450, 450, 375.5, 239.5])
    cam = CameraCalibration("cam0", model, np.eye(4), 0.0)
    path.write_text(camchain_text([cam], 0.0, ["/cam0/image_raw"]))
    return path


def child_import(bag: Path, out: Path, calib: Path) -> None:
    """Runs in the child: import, then print the child's own numbers as JSON."""
    from backend.cli import main

    start = time.perf_counter()
    code = main(["import", str(bag), str(out), "--calib", str(calib)])
    elapsed = time.perf_counter() - start
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print(
        json.dumps({"code": code, "import_s": elapsed, "peak_rss_mb": peak_kb / 1024})
    )


def bag_bytes(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def one(size_gb: float, storage: str, work: Path) -> dict:
    bag = work / (f"bench_{size_gb:g}GB" + (".bag" if storage == "ros1" else ""))
    frames, write_s = write_bag(bag, size_gb, storage)
    out = work / f"asl_{size_gb:g}GB"
    result = subprocess.run(
        [
            sys.executable,
            __file__,
            "--child",
            str(bag),
            str(out),
            str(camchain(work / "c.yaml")),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        raise SystemExit(f"import failed:\n{result.stderr}")
    numbers = json.loads(result.stdout.strip().splitlines()[-1])
    row = {
        "size_gb": bag_bytes(bag) / 1e9,
        "frames": frames,
        "write_s": write_s,
        **numbers,
    }
    shutil.rmtree(out)
    shutil.rmtree(bag) if bag.is_dir() else bag.unlink()
    return row


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--size-gb", type=float, nargs="+", default=[2.0], help="bag size(s) [2]"
    )
    parser.add_argument(
        "--storage", choices=["ros1", "sqlite3", "mcap"], default="ros1"
    )
    parser.add_argument(
        "--work", type=Path, help="folder for the bags [a temporary one]"
    )
    parser.add_argument("--child", nargs=3, type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child_import(*args.child)
        return
    work = args.work or Path(tempfile.mkdtemp(prefix="mobivio-bench-import-"))
    work.mkdir(parents=True, exist_ok=True)
    print("bag_GB  frames  write_s  import_s  import_MB_per_s  peak_RSS_MB")
    try:
        for size in args.size_gb:
            r = one(size, args.storage, work)
            rate = r["size_gb"] * 1e3 / r["import_s"]
            print(
                f"{r['size_gb']:6.2f}  {r['frames']:6d}  {r['write_s']:7.1f}"
                f"  {r['import_s']:8.1f}  {rate:15.1f}  {r['peak_rss_mb']:11.0f}"
            )
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
