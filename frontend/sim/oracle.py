"""Ground truth of a simulated sequence folder: camera poses, scene depth,
correspondences.

The simulator is deterministic, so the motion and the room are rebuilt exactly from
`simulation.yaml` and `device.yaml`; rays are cast on demand.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..camera import project, unproject
from ..config import from_dict, load_yaml
from ..datasets.device import load_device
from ..datasets.euroc import read_ground_truth
from ..datasets.tum import read_tum
from ..errors import MissingInputError
from ..geometry import StereoRig, inverse, triangulate
from ..types import Tracks
from .simulate import (
    MotionSource,
    Simulation,
    SimulatorConfig,
    scene_renderer,
    simulate,
)


class SimulationOracle:
    """Exact geometry of a sequence written by `mobivio simulate`."""

    def __init__(self, seq_dir: Path):
        seq_dir = Path(seq_dir)
        if not (seq_dir / "simulation.yaml").is_file():
            raise MissingInputError(
                f"{seq_dir}: no simulation.yaml; not a simulated sequence"
            )
        self.conf = from_dict(SimulatorConfig, load_yaml(seq_dir / "simulation.yaml"))
        noise = load_device(seq_dir / "device.yaml")
        trajectory = None
        if self.conf.motion.source is MotionSource.FILE:
            path = Path(self.conf.motion.trajectory_path)
            trajectory = (
                read_ground_truth(path) if path.suffix == ".csv" else read_tum(path)
            )
        self.sim: Simulation = simulate(self.conf, noise, trajectory)
        self.renderer = scene_renderer(self.conf, self.sim.ground_truth)
        states = self.sim.motion.state(self.sim.frame_t)
        self._world_from_cam = [
            states.world_from_body @ c.body_from_cam for c in self.sim.cameras
        ]

    def world_from_cam(self, cam: int, frame: int) -> np.ndarray:
        return self._world_from_cam[cam][frame]

    def ray_distance(self, cam: int, frame: int, uv: np.ndarray) -> np.ndarray:
        """(N,) distance along the unit bearing of pixels uv (N, 2) to the first
        surface."""
        model = self.sim.cameras[cam].model
        return self.renderer.cast(self.world_from_cam(cam, frame), unproject(model, uv))

    def points_world(self, cam: int, frame: int, uv: np.ndarray) -> np.ndarray:
        """(N, 3) scene points seen at pixels uv."""
        model = self.sim.cameras[cam].model
        bearings = unproject(model, uv)
        d = self.renderer.cast(self.world_from_cam(cam, frame), bearings)
        T = self.world_from_cam(cam, frame)
        return (bearings * d[:, None]) @ T[:3, :3].T + T[:3, 3]

    def project(
        self, cam: int, frame: int, points_world: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) of world points and whether each is visible (in front,
        unoccluded)."""
        model = self.sim.cameras[cam].model
        cam_from_world = inverse(self.world_from_cam(cam, frame))
        pc = points_world @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
        front = pc[:, 2] > 0.05
        uv = np.full((len(pc), 2), np.nan)
        uv[front] = project(model, pc[front])
        visible = (
            front
            & (uv[:, 0] >= 0)
            & (uv[:, 0] <= model.width - 1)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] <= model.height - 1)
        )
        if visible.any():
            dist = self.renderer.cast(
                self.world_from_cam(cam, frame),
                pc[visible] / np.linalg.norm(pc[visible], axis=1, keepdims=True),
            )
            visible[np.flatnonzero(visible)] = (
                dist > np.linalg.norm(pc[visible], axis=1) - 0.01
            )
        return uv, visible


@dataclass(frozen=True)
class TrackAccuracy:
    num_tracks: int
    num_observations: int
    median_track_length: float
    fraction_tracks_off: float  # tracks with any observation > threshold from the truth
    fraction_observations_off: float
    median_error_px: float
    p99_error_px: float
    # the same over the observations at keyframes only (all the smoother sees); NaN
    # without keyframe flags
    keyframe_fraction_observations_off: float = float("nan")
    keyframe_median_error_px: float = float("nan")
    keyframe_p99_error_px: float = float("nan")


def _error_stats(e: np.ndarray, max_error_px: float) -> tuple[float, float, float]:
    """Share above the threshold, median and p99 of errors (inf: point hidden)."""
    if not len(e):
        return 0.0, 0.0, 0.0
    finite = e[np.isfinite(e)]
    p99 = float(np.percentile(finite, 99)) if len(finite) else float("inf")
    return float(np.mean(e > max_error_px)), float(np.median(e)), p99


def track_accuracy(
    oracle: SimulationOracle, tracks: Tracks, max_error_px: float = 2.0
) -> TrackAccuracy:
    """Compare cam0 tracks with the true image motion of the point each one started
    on."""
    left = tracks.cameras() == 0
    fid, tid, uv = tracks.frame_idx[left], tracks.track_id[left], tracks.uv[left]
    order = np.lexsort((fid, tid))
    fid, tid, uv = fid[order], tid[order], uv[order]
    starts = np.flatnonzero(np.r_[True, tid[1:] != tid[:-1]])
    ends = np.r_[starts[1:], len(tid)]
    errors = np.full(len(tid), np.nan)
    for f in np.unique(fid[starts]):  # anchor each track on its first observation
        s = starts[fid[starts] == f]
        X = oracle.points_world(0, int(f), uv[s])
        for k, (a, b) in enumerate(
            zip(s, ends[np.searchsorted(starts, s)], strict=True)
        ):
            errors[a] = 0.0
            for j in range(a + 1, b):
                truth, _ = oracle.project(0, int(fid[j]), X[k : k + 1])
                errors[j] = (
                    float(np.linalg.norm(uv[j] - truth[0]))
                    if np.all(np.isfinite(truth))
                    else np.inf
                )
    lengths = ends - starts
    off_track = np.array(
        [np.any(errors[a:b] > max_error_px) for a, b in zip(starts, ends, strict=True)]
    )
    later = np.ones(len(tid), bool)
    later[starts] = False
    kf = (
        (float("nan"),) * 3
        if tracks.keyframe is None
        else _error_stats(errors[later & tracks.keyframe[fid]], max_error_px)
    )
    return TrackAccuracy(
        len(starts),
        len(tid),
        float(np.median(lengths)),
        float(off_track.mean()),
        *_error_stats(errors[later], max_error_px),
        *kf,
    )


@dataclass(frozen=True)
class StereoAccuracy:
    num_matches: int  # first stereo observation of each track
    num_near: int  # of those with true depth within the band
    median_relative_error: float  # in the band
    p95_relative_error: float
    fraction_within_5pct: float


def stereo_depth_accuracy(
    oracle: SimulationOracle,
    tracks: Tracks,
    rig: StereoRig,
    band_m: tuple[float, float] = (2.5, 3.5),
) -> StereoAccuracy:
    """Depth triangulated at each track's first stereo match vs the rendered truth."""
    cams = tracks.cameras()
    assert tracks.xy is not None
    right = np.flatnonzero(cams == 1)
    if len(right) == 0:
        return StereoAccuracy(0, 0, float("nan"), float("nan"), float("nan"))
    order = right[np.lexsort((tracks.frame_idx[right], tracks.track_id[right]))]
    first = order[
        np.r_[True, tracks.track_id[order][1:] != tracks.track_id[order][:-1]]
    ]
    left_rows = {
        (f, t): k
        for k, (f, t, c) in enumerate(
            zip(tracks.frame_idx, tracks.track_id, cams, strict=True)
        )
        if c == 0
    }
    lk = np.array([left_rows[(tracks.frame_idx[k], tracks.track_id[k])] for k in first])
    depth = triangulate(rig, tracks.xy[lk], tracks.xy[first])[:, 2]
    true = np.empty(len(first))
    for f in np.unique(tracks.frame_idx[first]):
        sel = tracks.frame_idx[first] == f
        X = oracle.points_world(0, int(f), tracks.uv[lk[sel]])
        c = inverse(oracle.world_from_cam(0, int(f)))
        true[sel] = (X @ c[:3, :3].T + c[:3, 3])[:, 2]
    near = (true >= band_m[0]) & (true <= band_m[1])
    rel = np.abs(depth[near] - true[near]) / true[near]
    if not near.any():
        return StereoAccuracy(len(first), 0, float("nan"), float("nan"), float("nan"))
    return StereoAccuracy(
        len(first),
        int(near.sum()),
        float(np.median(rel)),
        float(np.percentile(rel, 95)),
        float(np.mean(rel < 0.05)),
    )
