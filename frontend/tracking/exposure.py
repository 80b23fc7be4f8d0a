"""Exposure compensation: track on an exposure-stabilized image stream.

Auto exposure changes each image by a gain and an offset, I' = g I + o. KLT and the
anchor refinement compare intensities directly, so a swing of a few tens of percent
between a track's birth image and the current one makes them fail or slide. Here each
image is mapped back to one reference exposure before tracking, S = (I - o) / g, so
every image the tracker compares (the previous frame, each track's birth image) is at
the same exposure.

(g, o) is fitted per frame from the tracks themselves: each track keeps the intensity
of its birth patch (the image blurred over a few pixels, at the reference exposure),
and the current image's blurred intensity at the track's position is g times it plus
o. Against birth patches rather than the previous frame, the estimate does not drift
from frame to frame. The exposure held is refitted at the tracked positions after KLT
and only replaced when the new one changes the image by more than `min_change_grey`
somewhere in its intensity range on two frames in a row (or by more than `step_grey`
on one), so on a camera without auto exposure the stream is the raw images, bit for
bit (on the simulator with constant exposure the fit moves the image by 0.5 grey
levels median; single frames reach 4.7 on TUM-VI room2's fast motion). A sudden step
(a light switched) would break KLT before that refit, so a first fit at the
gyro-predicted positions is used for the frame's KLT when it moves the image by more
than `step_grey`: it is too noisy to keep (misplaced samples dilute the gain).

This is DSO's and Basalt's affine brightness model with one (g, o) per image, fitted
from sparse tracks (Engel et al., "Direct Sparse Odometry", 2018, section 2.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True, kw_only=True)
class ExposureConfig:
    enabled: bool = True
    """Map each image to the reference exposure before tracking."""
    min_points: int = 15
    """Tracks needed to fit a gain and offset; with fewer the exposure is held."""
    min_change_grey: float = 2.0
    """Replace the held exposure when the new one moves some intensity of the image's
    range by more than this, grey levels (below it KLT does not notice)."""
    step_grey: float = 10.0
    """A sudden step, grey levels: before KLT, the fit at the gyro-predicted
    positions is used when it moves some intensity by more than this, and after KLT
    a fit moving it by more than this is kept at once."""


@dataclass(frozen=True)
class Exposure:
    """I = gain * S + offset: an image's intensities from the reference exposure's."""

    gain: float = 1.0
    offset: float = 0.0

    @property
    def is_identity(self) -> bool:
        return self.gain == 1.0 and self.offset == 0.0

    def stabilize(self, image: np.ndarray) -> np.ndarray:
        """The uint8 image at the reference exposure."""
        if self.is_identity:
            return image
        # addWeighted saturates to 0..255 (convertScaleAbs would fold negatives)
        return cv2.addWeighted(
            image, 1.0 / self.gain, image, 0.0, -self.offset / self.gain
        )

    def to_reference(self, levels: np.ndarray) -> np.ndarray:
        return (levels - self.offset) / self.gain


def blurred_levels(image: np.ndarray) -> np.ndarray:
    """The image blurred over ~2 px and at quarter size, float32: the local mean
    intensity that `sample` reads (insensitive to sub-pixel misalignment)."""
    return cv2.pyrDown(cv2.pyrDown(cv2.pyrDown(image.astype(np.float32))))


def sample(levels: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N,) blurred intensities at full-resolution pixels uv (N, 2)."""
    if len(uv) == 0:
        return np.empty(0)
    m = (uv / 8.0).astype(np.float32).reshape(-1, 1, 2)
    out = cv2.remap(
        levels, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return out.ravel().astype(np.float64)


def fit(
    reference: np.ndarray, observed: np.ndarray, prior: Exposure
) -> Exposure | None:
    """Robust fit of observed = gain * reference + offset (Cauchy reweighting on the
    residuals' MAD), with a weak pull towards `prior` for narrow intensity ranges."""
    ok = (reference > 8) & (reference < 240) & (observed > 8) & (observed < 240)
    p, q = reference[ok], observed[ok]
    if len(p) < 3:
        return None
    w = np.ones(len(p))
    g, o = prior.gain, prior.offset
    for _ in range(4):
        wp = w * p
        spp, sp, s1 = wp @ p, wp.sum(), w.sum()
        # a weak ridge towards the prior, against a narrow range of intensities:
        # 1e-3 of the gain's own information (its bias stays below 1e-3 of a change)
        lam_g, lam_o = 1e-3 * max(spp - sp * sp / s1, 1.0), 1e-6 * s1
        b0, b1 = wp @ q + lam_g * prior.gain, w @ q + lam_o * prior.offset
        a00, a11 = spp + lam_g, s1 + lam_o
        det = a00 * a11 - sp * sp
        g, o = (a11 * b0 - sp * b1) / det, (a00 * b1 - sp * b0) / det
        r = np.abs(q - g * p - o)
        scale = 1.4826 * float(np.partition(r, len(r) // 2)[len(r) // 2]) + 0.5
        w = 1.0 / (1.0 + (r / (2.0 * scale)) ** 2)
    if not (0.05 < g < 20.0):
        return None
    return Exposure(float(g), float(o))


class ExposureTracker:
    """The held exposure of a stream, refitted from tracks each frame."""

    def __init__(self, conf: ExposureConfig):
        self.conf = conf
        self.exposure = Exposure()
        self.fits = 0  # frames whose held exposure was replaced
        self.pending = False  # the last frame's fit moved the image
        self.gain_range = (1.0, 1.0)

    def _refit(
        self, levels: np.ndarray, reference: np.ndarray, uv: np.ndarray
    ) -> tuple[Exposure, float] | None:
        """The exposure fitted to tracks' birth levels `reference` (N,) at their
        positions `uv` (N, 2) in an image whose blurred levels are `levels`, and by
        how much it moves the held one's image (the largest change over the tracks'
        5-95 % range of intensities, grey levels)."""
        if not self.conf.enabled or len(uv) < self.conf.min_points:
            return None
        new = fit(reference, sample(levels, uv), self.exposure)
        if new is None:
            return None
        n = len(reference)
        lo, hi = np.partition(reference, [n // 20, n - 1 - n // 20])[
            [n // 20, n - 1 - n // 20]
        ]
        old = self.exposure
        moved = max(
            abs((new.gain - old.gain) * x + (new.offset - old.offset)) for x in (lo, hi)
        )
        return new, float(moved)

    def predict(
        self, levels: np.ndarray, reference: np.ndarray, uv: np.ndarray
    ) -> Exposure:
        """The exposure to track this frame with, from predicted positions: the held
        one unless the fit there shows a step."""
        got = self._refit(levels, reference, uv)
        if got is None or got[1] <= self.conf.step_grey:
            return self.exposure
        return got[0]

    def update(self, levels: np.ndarray, reference: np.ndarray, uv: np.ndarray) -> bool:
        """Refit from the tracked positions; returns whether the held exposure
        changed: when the fit moves the image by more than `step_grey`, or by more
        than `min_change_grey` on two frames in a row (one frame's fit alone can be
        off by that much on fast motion: up to 4.7 grey levels on a steady camera,
        measured on TUM-VI room2's motion; a smooth swing shows on every frame)."""
        got = self._refit(levels, reference, uv)
        moved = 0.0 if got is None else got[1]
        confirmed = moved > self.conf.step_grey or (
            moved > self.conf.min_change_grey and self.pending
        )
        self.pending = moved > self.conf.min_change_grey and not confirmed
        if got is None or not confirmed:
            return False
        new = got[0]
        self.exposure = new
        self.fits += 1
        lo, hi = self.gain_range
        self.gain_range = (min(lo, new.gain), max(hi, new.gain))
        return True
