"""The frontend's track table, built frame by frame (in memory, or spilled to disk).

A long sequence's table grows with its length (~56 bytes per observation: 36 MB for
120 s of mono at 30 Hz). With a spill folder the rows go to raw files as they come and
`save` streams them into `tracks.npz`, so the frontend's memory stays flat.
"""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path

import numpy as np

from ..files import npz_array, npz_file
from ..types import Tracks

# row fields of `Tracks`, in file order: (dtype, per-row shape)
ROW_FIELDS: dict[str, tuple[type, tuple[int, ...]]] = {
    "frame_idx": (np.int64, ()),
    "track_id": (np.int64, ()),
    "camera": (np.int64, ()),
    "uv": (np.float64, (2,)),
    "xy": (np.float64, (2,)),
}


class TrackTableBuilder:
    """Rows appended per frame and camera; per-frame and per-track counts kept."""

    def __init__(self, num_frames: int, spill_dir: Path | None = None):
        self.num_rows = 0
        self.cam0_per_frame = np.zeros(num_frames, np.int64)
        self.cam0_track_length: Counter[int] = Counter()
        self.spill_dir = Path(spill_dir) if spill_dir is not None else None
        self._chunks: dict[str, list[np.ndarray]] = {k: [] for k in ROW_FIELDS}
        self._files = None
        if self.spill_dir is not None:
            self.spill_dir.mkdir(parents=True, exist_ok=True)
            # kept open while rows arrive, closed by save()
            self._files = {
                k: open(self.spill_dir / f"{k}.raw", "wb")  # noqa: SIM115
                for k in ROW_FIELDS
            }

    def add(
        self,
        frame: int,
        camera: int,
        track_ids: np.ndarray,
        uv: np.ndarray,
        xy: np.ndarray,
    ) -> None:
        n = len(track_ids)
        values = {
            "frame_idx": np.full(n, frame, np.int64),
            "track_id": np.asarray(track_ids, np.int64),
            "camera": np.full(n, camera, np.int64),
            "uv": np.asarray(uv, np.float64).reshape(n, 2),
            "xy": np.asarray(xy, np.float64).reshape(n, 2),
        }
        for name, v in values.items():
            if self._files is not None:
                self._files[name].write(np.ascontiguousarray(v).tobytes())
            else:
                self._chunks[name].append(v)
        self.num_rows += n
        if camera == 0:
            self.cam0_per_frame[frame] += n
            self.cam0_track_length.update(values["track_id"].tolist())

    def _frame_arrays(self, frame_timestamps, keyframe, frame_status) -> dict:
        return {
            "frame_timestamps": np.asarray(frame_timestamps, np.float64),
            "keyframe": np.asarray(keyframe, bool),
            "frame_status": np.asarray(frame_status, np.int64),
        }

    def build(self, frame_timestamps, keyframe, frame_status) -> Tracks:
        """The table in memory (not for a spilled builder)."""
        if self._files is not None:
            raise RuntimeError("a spilled track table is saved, not built in memory")
        cols = {
            name: (
                np.concatenate(self._chunks[name])
                if self._chunks[name]
                else np.empty((0, *shape), dtype)
            )
            for name, (dtype, shape) in ROW_FIELDS.items()
        }
        return Tracks(
            **self._frame_arrays(frame_timestamps, keyframe, frame_status), **cols
        )

    def save(self, path: Path, frame_timestamps, keyframe, frame_status) -> None:
        """Write `tracks.npz` (the format of `Tracks.save`) atomically."""
        if self._files is None or self.spill_dir is None:
            self.build(frame_timestamps, keyframe, frame_status).save(path)
            return
        for f in self._files.values():
            f.close()
        fmt = np.lib.format
        with npz_file(path) as zf:
            arrays = self._frame_arrays(frame_timestamps, keyframe, frame_status)
            for name, array in arrays.items():
                npz_array(zf, name, array)
            for name, (dtype, shape) in ROW_FIELDS.items():
                header = {
                    "descr": fmt.dtype_to_descr(np.dtype(dtype)),
                    "fortran_order": False,
                    "shape": (self.num_rows, *shape),
                }
                with zf.open(f"{name}.npy", "w", force_zip64=True) as out:
                    fmt.write_array_header_1_0(out, header)
                    with open(self.spill_dir / f"{name}.raw", "rb") as raw:
                        shutil.copyfileobj(raw, out, 1 << 20)
        shutil.rmtree(self.spill_dir, ignore_errors=True)
