"""Tracking through auto-exposure changes: locally standardized images."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from frontend.datasets import load_sequence
from frontend.tracking.photometric import normalize
from frontend.tracking.tracker import FrontendConfig, run_frontend

from .conftest import shared


def test_normalization_is_invariant_to_gain_and_offset(rng):
    """Analytic property: a I + b standardizes to the same image (to quantization
    and the eps floor), while the raw images differ by tens of grey levels."""
    image = cv2.GaussianBlur(rng.uniform(0, 255, (120, 160)), (0, 0), 2).astype(
        np.float32
    )
    image = np.clip((image - image.mean()) * 4 + 128, 0, 255).astype(np.uint8)
    changed = np.clip(0.6 * image.astype(float) + 30, 0, 255).astype(np.uint8)
    assert np.abs(changed.astype(int) - image).mean() > 20
    a, b = normalize(image, 4.0, eps=0.5), normalize(changed, 4.0, eps=0.5)
    assert np.percentile(np.abs(a.astype(int) - b), 95) <= 3


def test_gain_step_keeps_tracks(tmp_path):
    """Real EuRoC frames with the exposure stepping to 0.6x + 20 grey levels at frame
    20: on raw images KLT loses nearly every track across the step (11 of 250 kept,
    measured); on standardized images at least 95 % survive (measured: all)."""
    seq = load_sequence(shared("euroc/V1_01_micro"))
    left, n = seq.images[0], 40
    paths = []
    for i in range(n):
        img = cv2.imread(str(left.paths[i]), cv2.IMREAD_GRAYSCALE)
        if i >= 20:
            img = np.clip(img * 0.6 + 20, 0, 255).astype(np.uint8)
        paths.append(tmp_path / f"{i}.png")
        cv2.imwrite(str(paths[-1]), img)
    stream = dataclasses.replace(
        left, timestamps=left.timestamps[:n], paths=tuple(paths)
    )
    mono = dataclasses.replace(seq, images=(stream,), cameras=seq.cameras[:1])

    def survivors(sigma: float) -> tuple[int, int]:
        tracks, _ = run_frontend(FrontendConfig(photometric_sigma_px=sigma), mono)
        assert tracks is not None
        before = set(tracks.track_id[tracks.frame_idx == 19].tolist())
        after = set(tracks.track_id[tracks.frame_idx == 21].tolist())
        return len(before), len(before & after)

    total, kept = survivors(3.0)
    assert kept >= 0.95 * total
    total_raw, kept_raw = survivors(0.0)
    assert kept_raw < 0.5 * total_raw
