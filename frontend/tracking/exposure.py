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
somewhere in its intensity range, and by more than `min_significance` standard
deviations of the fit, so on a camera without auto exposure the stream is the raw
images, bit for bit (on the simulator with constant exposure the fit moves the image
by 0.5 grey levels median, at most 1.7 over three sequences). A sudden step (a light
switched) would break KLT before that refit, so a first fit at the gyro-predicted
positions is used for the frame's KLT when it moves the image by more than
`step_grey`: it is too noisy to keep (misplaced samples dilute the gain; on TUM-VI
room2's fast motion it moves a steady image by up to 13 grey levels, at 2.4 standard
deviations at most, hence the significance test).

This is DSO's and Basalt's affine brightness model with one (g, o) per image, fitted
from sparse tracks (Engel et al., "Direct Sparse Odometry", 2018, section 2.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..config_ranges import between, nonneg, ranged


@dataclass(frozen=True, kw_only=True)
class ExposureConfig:
    enabled: bool = True
    """Map each image to the reference exposure before tracking."""
    min_points: int = ranged(15, between(3, 100_000))
    """Tracks needed to fit a gain and offset; with fewer the exposure is held."""
    min_change_grey: float = ranged(2.0, nonneg(255))
    """Replace the held exposure when the new one moves some intensity of the image's
    range by more than this, grey levels (below it KLT does not notice)."""
    min_significance: float = ranged(4.0, nonneg(1000))
    """... and by more than this many standard deviations of the fit (a fit from
    misplaced or few tracks is too uncertain to act on)."""
    step_grey: float = ranged(10.0, nonneg(255))
    """Before KLT, use the fit at the gyro-predicted positions when it moves some
    intensity by more than this, grey levels (a sudden step)."""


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


@dataclass(frozen=True)
class Fit:
    exposure: Exposure
    covariance: np.ndarray  # (2, 2) of (gain, offset)

    def std_at(self, level: float) -> float:
        """Standard deviation of the fitted intensity at `level`, grey levels."""
        x = np.array([level, 1.0])
        return float(np.sqrt(max(x @ self.covariance @ x, 0.0)))


def fit(reference: np.ndarray, observed: np.ndarray, prior: Exposure) -> Fit | None:
    """Robust fit of observed = gain * reference + offset (Cauchy reweighting on the
    residuals' MAD), with a weak pull towards `prior` for narrow intensity ranges,
    and its covariance (the robust scale squared over the weighted information)."""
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
    cov = scale**2 / det * np.array([[a11, -sp], [-sp, a00]])
    return Fit(Exposure(float(g), float(o)), cov)


class ExposureTracker:
    """The held exposure of a stream, refitted from tracks each frame."""

    def __init__(self, conf: ExposureConfig):
        self.conf = conf
        self.exposure = Exposure()
        self.changes = 0  # frames whose held exposure was replaced
        self.gain_range = (1.0, 1.0)

    def _refit(
        self, levels: np.ndarray, reference: np.ndarray, uv: np.ndarray, grey: float
    ) -> Exposure | None:
        """The exposure fitted to tracks' birth levels `reference` (N,) at their
        positions `uv` (N, 2) in an image whose blurred levels are `levels`, or None
        unless it moves the held one's image by more than `grey` grey levels and
        `min_significance` standard deviations at the tracks' 5 or 95 % intensity."""
        if not self.conf.enabled or len(uv) < self.conf.min_points:
            return None
        got = fit(reference, sample(levels, uv), self.exposure)
        if got is None:
            return None
        n = len(reference)
        lo, hi = np.partition(reference, [n // 20, n - 1 - n // 20])[
            [n // 20, n - 1 - n // 20]
        ]
        new, old = got.exposure, self.exposure
        for x in (lo, hi):
            moved = abs((new.gain - old.gain) * x + (new.offset - old.offset))
            if moved > grey and moved > self.conf.min_significance * got.std_at(x):
                return new
        return None

    def predict(
        self, levels: np.ndarray, reference: np.ndarray, uv: np.ndarray
    ) -> Exposure:
        """The exposure to track this frame with, from predicted positions: the held
        one unless the fit there shows a step."""
        new = self._refit(levels, reference, uv, self.conf.step_grey)
        return self.exposure if new is None else new

    def update(self, levels: np.ndarray, reference: np.ndarray, uv: np.ndarray) -> bool:
        """Refit from the tracked positions; returns whether the held exposure
        changed."""
        new = self._refit(levels, reference, uv, self.conf.min_change_grey)
        if new is None:
            return False
        self.exposure = new
        self.changes += 1
        lo, hi = self.gain_range
        self.gain_range = (min(lo, new.gain), max(hi, new.gain))
        return True
