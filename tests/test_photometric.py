"""Tracking through auto-exposure changes: exposure compensation (the default) and
locally standardized images."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from frontend.datasets import load_sequence
from frontend.tracking.exposure import (
    Exposure,
    ExposureConfig,
    ExposureTracker,
    blurred_levels,
    fit,
    sample,
)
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


def _stepped(tmp_path, gain: float, offset: float):
    """40 real EuRoC cam0 frames, the exposure stepping to gain I + offset at frame
    20 (mono)."""
    seq = load_sequence(shared("euroc/V1_01_micro"))
    left, n = seq.images[0], 40
    paths = []
    for i in range(n):
        img = cv2.imread(str(left.paths[i]), cv2.IMREAD_GRAYSCALE)
        if i >= 20:
            img = np.clip(img * gain + offset, 0, 255).astype(np.uint8)
        paths.append(tmp_path / f"{i}.png")
        cv2.imwrite(str(paths[-1]), img)
    stream = dataclasses.replace(
        left, timestamps=left.timestamps[:n], paths=tuple(paths)
    )
    return dataclasses.replace(seq, images=(stream,), cameras=seq.cameras[:1])


def _survivors(conf: FrontendConfig, seq) -> tuple[int, int]:
    tracks, _ = run_frontend(conf, seq)
    assert tracks is not None
    # the last tracked frame before the step and the first after it (slow motion:
    # frames may be skipped)
    tracked = np.unique(tracks.frame_idx)
    f0, f1 = tracked[tracked < 20].max(), tracked[tracked >= 20].min()
    before = set(tracks.track_id[tracks.frame_idx == f0].tolist())
    after = set(tracks.track_id[tracks.frame_idx == f1].tolist())
    return len(before), len(before & after)


RAW = ExposureConfig(enabled=False)


def test_gain_step_keeps_tracks(tmp_path):
    """Real EuRoC frames with the exposure stepping to 0.6x + 20 grey levels at frame
    20: on raw images KLT loses nearly every track across the step (11 of 250 kept,
    measured); with the default exposure compensation, and on standardized images,
    at least 95 % survive (measured: all 250, both)."""
    mono = _stepped(tmp_path, 0.6, 20)
    total, kept = _survivors(FrontendConfig(), mono)
    assert kept >= 0.95 * total
    total, kept = _survivors(FrontendConfig(exposure=RAW, photometric_sigma_px=3), mono)
    assert kept >= 0.95 * total
    total_raw, kept_raw = _survivors(FrontendConfig(exposure=RAW), mono)
    assert kept_raw < 0.5 * total_raw


def test_exposure_fit_recovers_the_applied_step(rng):
    """The robust fit against the transform applied to a real image: blurred levels at
    300 corners of a EuRoC frame, and of the frame at 0.7x + 25 with 10 % of the
    points moved far off (mismatches). Recovered within 0.4 grey levels over 80-220
    (measured 0.13); an unweighted fit is pulled 3.6-6.7 grey levels off."""
    seq = load_sequence(shared("euroc/V1_01_micro"))
    img = cv2.imread(str(seq.images[0].paths[0]), cv2.IMREAD_GRAYSCALE)
    bright = np.clip(np.rint(img * 0.7 + 25.0), 0, 255).astype(np.uint8)
    uv = cv2.goodFeaturesToTrack(img, 300, 0.001, 10).reshape(-1, 2).astype(float)
    ref, now = sample(blurred_levels(img), uv), sample(blurred_levels(bright), uv)
    bad = rng.choice(len(uv), len(uv) // 10, replace=False)
    now[bad] = rng.uniform(0, 255, len(bad))
    result = fit(ref, now, Exposure())
    assert result is not None
    got = result.exposure
    x = np.array([80.0, 220.0])  # the corners' levels, 5-95 %
    assert np.abs(got.gain * x + got.offset - (0.7 * x + 25)).max() < 0.4
    ok = (ref > 8) & (ref < 240) & (now > 8) & (now < 240)
    g, o = np.polyfit(ref[ok], now[ok], 1)
    assert np.abs(g * x + o - (0.7 * x + 25)).max() > 2.0


def test_constant_exposure_tracks_bit_for_bit_as_raw():
    """Without exposure changes the compensation never engages: the tracks are those
    of the raw images, identical (a fit that wandered on noise would move them)."""
    seq = load_sequence(shared("euroc/V1_01_micro"))
    mono = dataclasses.replace(seq, images=seq.images[:1], cameras=seq.cameras[:1])
    a, stats = run_frontend(FrontendConfig(), mono)
    b, _ = run_frontend(FrontendConfig(exposure=RAW), mono)
    assert a is not None and b is not None
    assert stats.exposure_changes == 0
    np.testing.assert_array_equal(a.track_id, b.track_id)
    np.testing.assert_array_equal(a.uv, b.uv)


def test_exposure_changes_only_when_significant(rng):
    """A 3-grey-level change fitted from consistent tracks replaces the held
    exposure; the same mean change from tracks scattered by 15 grey levels (a fit
    from misplaced samples) does not; a step replaces it."""
    tracker = ExposureTracker(ExposureConfig())
    n = 60
    ref = rng.uniform(30, 220, n)
    cells = np.column_stack([np.arange(n) % 10, np.arange(n) // 10])
    uv = 8.0 * cells  # eighth-size pixel centres: sample() reads them exactly

    def frame(values: np.ndarray) -> bool:
        levels = np.zeros((8, 12), np.float32)
        levels[cells[:, 1], cells[:, 0]] = values
        return tracker.update(levels, ref, uv)

    assert not frame(ref + 3.0 + rng.normal(0, 15, n))
    assert tracker.exposure == Exposure()
    assert frame(ref + 3.0 + rng.normal(0, 0.3, n))
    assert abs(tracker.exposure.gain - 1.0) < 1e-3  # measured 3e-4
    assert abs(tracker.exposure.offset - 3.0) < 0.07  # measured 0.02
    assert frame(0.6 * ref + 20.0)
    assert abs(tracker.exposure.gain - 0.6) < 1e-3  # measured 4e-4
