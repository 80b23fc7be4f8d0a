"""A far outdoor scene: a coastal cliff (or a façade across a river) seen over water.

World frame: x along the shore, y inland, z up; the water is the plane z = 0 and the
cliff face is the plane y = 0, facing the sea (y < 0). Everything a camera can track
is tens to hundreds of metres away: the cliff band, and a band of hills behind it
(`backdrop_distance_m` inland). The water is uniform and the sky a smooth gradient
(no corners in either); between water and cliff a band of surf whose foam scrolls
towards the shore over time, so features there do not move rigidly with the scene.
Texels are sized from the path's distance, about one pixel each, so no face is
minified into aliasing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config_ranges import between, nonneg, pos, ranged
from .scene import Face, make_texture


@dataclass(frozen=True, kw_only=True)
class CoastConfig:
    """The coast scene (`SceneConfig.kind: coast`)."""

    cliff_height_m: float = ranged(45.0, pos(5000))
    """Height of the cliff (or façade) face above the water, metres."""
    cliff_length_m: float = ranged(600.0, pos(1e5))
    """Length of the cliff along the shore, centred on the path, metres."""
    backdrop_distance_m: float = ranged(200.0, pos(1e5))
    """Hills behind the cliff: their face's distance inland from the cliff, metres
    (0: none)."""
    backdrop_height_m: float = ranged(150.0, pos(1e4))
    """Height of the hills' band above the water, metres."""
    backdrop_length_m: float = ranged(4000.0, pos(1e6))
    """Length of the hills' band along the shore, metres."""
    surf_width_m: float = ranged(12.0, nonneg(1000))
    """Width of the surf band at the foot of the cliff, metres (0: no surf)."""
    surf_speed_m_s: float = ranged(1.5, nonneg(100))
    """Speed at which the surf's foam moves towards the shore, m/s."""
    water_intensity: float = ranged(90.0, between(0, 255))
    """Grey level of the (uniform, featureless) water."""
    sky_intensity: tuple[float, ...] = ranged(
        (215.0, 170.0), between(0, 255), lengths=(2,)
    )
    """Grey level of the sky at the horizon and at the zenith (a smooth gradient)."""
    texels_per_pixel: float = ranged(1.2, pos(100))
    """Texture detail: texels per image pixel at the path's distance from a face
    (about 1: no minification aliasing, no blur)."""
    focal_px: float = ranged(260.0, pos(1e5))
    """Focal length the texel size is computed for, pixels (the camera's)."""


def foam_texture(height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """Periodic foam streaks on dark water, (H, W) float32: low-pass noise built in
    the Fourier domain (so it wraps seamlessly along both axes when scrolled),
    thresholded softly into bright foam."""
    spectrum = rng.standard_normal((height, width)) + 1j * rng.standard_normal(
        (height, width)
    )
    fy = np.fft.fftfreq(height)[:, None]
    fx = np.fft.fftfreq(width)[None, :]
    # streaks along the shore (v) are longer than across it (u = towards the shore)
    radius = np.hypot(fx / 1.0, fy / 0.25)
    noise = np.real(np.fft.ifft2(spectrum * np.exp(-((radius / 0.1) ** 2))))
    noise /= noise.std() + 1e-12
    foam = 1.0 / (1.0 + np.exp(-3.0 * (noise - 0.5)))
    return (60.0 + 170.0 * foam).astype(np.float32)


def _uniform(value: float) -> np.ndarray:
    return np.full((2, 2), value, np.float32)


def _texel_m(distance_m: float, conf: CoastConfig) -> float:
    return max(distance_m, 1.0) / (conf.focal_px * conf.texels_per_pixel)


def _face(origin, u_axis, v_axis, size, texel_m, rng, flow=0.0) -> Face:
    h = max(2, int(np.ceil(size[1] / texel_m)))
    w = max(2, int(np.ceil(size[0] / texel_m)))
    texture = foam_texture(h, w, rng) if flow else make_texture(h, w, rng)
    return Face(
        np.asarray(origin, float),
        np.asarray(u_axis, float),
        np.asarray(v_axis, float),
        (float(size[0]), float(size[1])),
        texture,
        flow_m_s=flow,
    )


def build_coast(
    conf: CoastConfig, rng: np.random.Generator, path_m: np.ndarray
) -> list[Face]:
    """Water, surf, cliff and hills around a camera path `path_m` (N, 3)."""
    x_mid = float(np.median(path_m[:, 0]))
    distance = float(np.median(np.abs(path_m[:, 1])))  # from the cliff face
    ex, ey, ez = np.eye(3)
    x0 = x_mid - conf.cliff_length_m / 2
    faces = [
        _face(
            (x0, 0.0, 0.0),
            ex,
            ez,
            (conf.cliff_length_m, conf.cliff_height_m),
            _texel_m(distance, conf),
            rng,
        )
    ]
    if conf.backdrop_distance_m > 0:
        far = distance + conf.backdrop_distance_m
        faces.append(
            _face(
                (x_mid - conf.backdrop_length_m / 2, conf.backdrop_distance_m, 0.0),
                ex,
                ez,
                (conf.backdrop_length_m, conf.backdrop_height_m),
                _texel_m(far, conf),
                rng,
            )
        )
    water_y = 4.0 * max(distance, 100.0)
    half = max(conf.backdrop_length_m, conf.cliff_length_m) / 2
    surf = conf.surf_width_m
    faces.append(
        Face(
            np.array([x_mid - half, -water_y, 0.0]),
            ey,
            ex,
            (water_y - surf, 2 * half),
            _uniform(conf.water_intensity),
        )
    )
    if surf > 0:
        # u points towards the shore: the foam scrolls along u
        faces.append(
            _face(
                (x0, -surf, 0.0),
                ey,
                ex,
                (surf, conf.cliff_length_m),
                _texel_m(distance, conf),
                rng,
                flow=conf.surf_speed_m_s,
            )
        )
    return faces
