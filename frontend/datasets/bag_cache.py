"""A bag as a sequence: `load_sequence("run.bag")` imports it once into a cache folder
(an ASL folder, reused while the bag and its calibration are unchanged) and reads
that. The calibration is found beside the bag, named as Kalibr names its outputs:
`<bag>-camchain-imucam.yaml`, `camchain-imucam-<bag>.yaml` or `camchain-imucam.yaml`
(and `<bag>-imu.yaml`, `imu-<bag>.yaml` or `imu.yaml` for the noise).

Cache: `$MOBIVIO_CACHE_DIR`, else `$XDG_CACHE_HOME/mobivio`, else `~/.cache/mobivio`;
one folder per bag under `bags/`, safe to delete.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import re
from pathlib import Path

from ..errors import InputError
from ..types import Sequence
from .atomic import atomic_dir, write_text_atomic
from .bag_import import BagImportConfig, import_bag
from .euroc import load_sequence as load_asl
from .registry import register_reader
from .rosbag import bag_root, is_bag

logger = logging.getLogger(__name__)

IMPORT_VERSION = 1
"""Bumped when the import writes something different: old cache folders are unused."""


def cache_dir() -> Path:
    """Where imported bags are kept."""
    if os.environ.get("MOBIVIO_CACHE_DIR"):
        return Path(os.environ["MOBIVIO_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mobivio"


def _stem(root: Path) -> str:
    return root.name[: -len(".bag")] if root.name.endswith(".bag") else root.name


def sidecar(root: Path, kind: str) -> Path | None:
    """The Kalibr file of `kind` ('camchain-imucam' or 'imu') beside the bag."""
    stem = _stem(root)
    for name in (f"{stem}-{kind}.yaml", f"{kind}-{stem}.yaml", f"{kind}.yaml"):
        for folder in (root.parent, root) if root.is_dir() else (root.parent,):
            if (folder / name).is_file():
                return folder / name
    return None


def _fingerprint(paths: list[Path]) -> str:
    parts = [f"v{IMPORT_VERSION}"]
    for path in paths:
        files = [path]
        if path.is_dir():
            files = sorted(p for p in path.rglob("*") if p.is_file())
        for f in files:
            st = f.stat()
            parts.append(f"{f.resolve()}:{st.st_size}:{st.st_mtime_ns}")
    return hashlib.sha1("\n".join(parts).encode()).hexdigest()[:12]


def load_bag_sequence(path: Path) -> Sequence:
    """The bag at `path` as a sequence (imported into the cache on first use)."""
    root = bag_root(path) or Path(path)
    calib = sidecar(root, "camchain-imucam")
    if calib is None:
        raise InputError(
            f"{root}: no Kalibr calibration beside the bag ({_stem(root)}-camchain-"
            "imucam.yaml or camchain-imucam.yaml); put it there, or run `mobivio"
            f" import {root} OUT_DIR --calib CAMCHAIN_YAML`"
        )
    imu_calib = sidecar(root, "imu")
    used = [root, calib, *([imu_calib] if imu_calib else [])]
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", _stem(root)).lstrip(".") or "bag"
    dest = cache_dir() / "bags" / f"{safe}-{_fingerprint(used)}"
    if not (dest / "import.json").is_file():
        conf = BagImportConfig(calib_path=calib, imu_calib_path=imu_calib)
        logger.info("importing %s into %s (reused next time)", root, dest)
        with atomic_dir(dest) as tmp:
            result = import_bag(root, tmp, conf)
            info = {
                "source": str(root.resolve()),
                "calib": str(calib.resolve()),
                "imu_calib": str(imu_calib.resolve()) if imu_calib else None,
                "topics": dataclasses.asdict(result.topics),
            }
            write_text_atomic(tmp / "import.json", json.dumps(info, indent=1))
    return dataclasses.replace(load_asl(dest), name=_stem(root))


register_reader(
    "rosbag",
    is_bag,
    load_bag_sequence,
    "ROS 1 .bag or ROS 2 bag folder (sqlite3 or mcap) with a Kalibr"
    " camchain-imucam.yaml beside it",
)
