"""A textured room with boxes (or a far coast, `coast.py`), ray cast on the CPU with
open3d's RaycastingScene.

Every surface is a textured rectangle ("face"). A ray's hit point is mapped to
texture coordinates on its face and looked up in one texture atlas (bilinear), so
each pixel's intensity comes from the exact 3D point the lens model sends it to.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import pixel_grid, unproject
from ..config import StrEnum
from ..config_ranges import UNIT, between, nonneg, pos, ranged
from ..types import CameraModel


@dataclass(frozen=True)
class Face:
    """A textured rectangle: points origin + a * u_axis + b * v_axis, 0<=a<=size_u."""

    origin: np.ndarray  # (3,) metres, world
    u_axis: np.ndarray  # (3,) unit vector
    v_axis: np.ndarray  # (3,) unit vector
    size_m: tuple[float, float]  # extent along u and v, metres
    texture: np.ndarray  # (H, W) float32 intensities 0..255; H along v, W along u
    flow_m_s: float = 0.0  # the texture scrolls along u at this speed (surf), m/s

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.u_axis, self.v_axis)
        return n / np.linalg.norm(n)


class SceneKind(StrEnum):
    ROOM = "room"
    COAST = "coast"


@dataclass(frozen=True, kw_only=True)
class SceneConfig:
    """The rendered environment."""

    kind: SceneKind = SceneKind.ROOM
    """room: a closed textured room with boxes (near, 0.5-6 m); coast: water, surf,
    a cliff and hills tens to hundreds of metres away under a featureless sky
    (`SimulatorConfig.coast`)."""
    room_size_m: tuple[float, ...] = ranged((6.0, 5.0, 3.0), pos(1000), lengths=(3,))
    """Room extent along x, y, z in metres (grown to fit a trajectory if needed)."""
    num_boxes: int = ranged(10, between(0, 1000))
    """Boxes standing along the walls."""
    texel_m: float = ranged(0.006, pos(1))
    """Texture resolution, metres per texel."""
    ambient: float = ranged(0.45, UNIT)
    """Share of light that does not depend on the surface orientation (0..1)."""
    image_noise_sigma: float = ranged(2.0, nonneg(255))
    """Gaussian sensor noise, grey levels (0..255)."""


def make_texture(height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """Corner-rich texture: multi-scale noise plus random shapes, (H, W) float32."""
    tex = np.zeros((height, width), np.float32)
    for cell, weight in ((160, 45.0), (40, 25.0), (10, 15.0), (3, 8.0)):
        small = rng.standard_normal((height // cell + 2, width // cell + 2)).astype(
            np.float32
        )
        tex += weight * cv2.resize(
            small, (width, height), interpolation=cv2.INTER_CUBIC
        )
    tex += 128.0
    num_shapes = int(height * width / 900)
    for _ in range(num_shapes):
        colour = float(rng.uniform(10, 245))
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
        size = int(rng.integers(4, 45))
        kind = rng.integers(0, 3)
        if kind == 0:
            cv2.rectangle(
                tex, (x, y), (x + size, y + int(size * rng.uniform(0.4, 2))), colour, -1
            )
        elif kind == 1:
            cv2.circle(tex, (x, y), size // 2, colour, -1)
        else:
            x2, y2 = x + int(rng.integers(-60, 60)), y + int(rng.integers(-60, 60))
            cv2.line(tex, (x, y), (x2, y2), colour, int(rng.integers(2, 6)))
    blurred = cv2.GaussianBlur(tex, (0, 0), 0.8)
    return np.clip(blurred, 0, 255)


def _box_faces(center, size, yaw, rng, texel_m, inward: bool) -> list[Face]:
    c, s = np.cos(yaw), np.sin(yaw)
    axes = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # rows: box x, y, z
    half = np.asarray(size) / 2
    faces = []
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        for sign in (-1.0, 1.0):
            u, v = axes[i], axes[j]
            if (sign < 0) != inward:
                u, v = v, u  # normal = u x v points outward (or inward for a room)
                su, sv = size[j], size[i]
            else:
                su, sv = size[i], size[j]
            corner = (
                center
                + sign * half[k] * axes[k]
                - half[i] * axes[i]
                - half[j] * axes[j]
            )
            h = max(2, int(np.ceil(sv / texel_m)))
            w = max(2, int(np.ceil(su / texel_m)))
            faces.append(Face(corner, u, v, (su, sv), make_texture(h, w, rng)))
    return faces


def build_room(
    conf: SceneConfig, rng: np.random.Generator, keep_clear: np.ndarray | None = None
) -> list[Face]:
    """Room (origin at a floor corner) plus boxes, avoiding points in `keep_clear`."""
    size = np.asarray(conf.room_size_m, float)
    room_texel = max(
        conf.texel_m * 1.5, float(size.max()) / 2500
    )  # keeps the atlas small
    faces = _box_faces(size / 2, size, 0.0, rng, room_texel, inward=True)
    placed, tries = 0, 0
    while placed < conf.num_boxes and tries < 50 * max(conf.num_boxes, 1):
        tries += 1
        box = rng.uniform([0.3, 0.3, 0.3], [1.0, 1.0, 1.2])
        wall = rng.integers(0, 4)
        along = rng.uniform(0.6, size[wall % 2] - 0.6) if wall < 2 else None
        x = rng.uniform(0.6, size[0] - 0.6)
        y = rng.uniform(0.6, size[1] - 0.6)
        offset = 0.1 + box.max() / 2
        x, y = {
            0: (offset, along or y),
            1: (x, offset),
            2: (size[0] - offset, y),
            3: (x, size[1] - offset),
        }[int(wall)]
        center = np.array([x, y, box[2] / 2])
        if (
            keep_clear is not None
            and np.min(np.linalg.norm(keep_clear[:, :2] - center[:2], axis=1))
            < box.max() + 0.5
        ):
            continue
        faces += _box_faces(
            center, box, rng.uniform(0, np.pi), rng, conf.texel_m, False
        )
        placed += 1
    return faces


_PAD = 2  # texels of replicated border around each face in the atlas


class Renderer:
    """Casts one ray per pixel through a lens model into a list of faces."""

    def __init__(
        self,
        faces: list[Face],
        ambient: float = 0.45,
        sky: tuple[float, float] | None = None,
        mip_levels: int = 0,
    ):
        """`sky`: grey levels at the horizon and zenith of rays that hit nothing
        (a smooth gradient); None: black. `mip_levels` > 0: texture looked up at
        the level of detail of each ray's footprint (distance and incidence; blurred
        copies of the atlas, blended between the two nearest), as a lens and a
        pixel's area would average far and grazing surfaces; 0: always the full
        texture (near scenes, where a pixel never covers many texels)."""
        import open3d as o3d

        self._o3d = o3d
        self.faces = faces
        self._sky = sky
        verts: list[np.ndarray] = []
        tris: list[list[int]] = []
        for f in faces:
            a = f.origin
            b, c = a + f.u_axis * f.size_m[0], a + f.v_axis * f.size_m[1]
            d = b + f.v_axis * f.size_m[1]
            base = len(verts)
            verts += [a, b, d, c]
            tris += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor.from_numpy(np.asarray(verts, np.float32)),
            o3d.core.Tensor.from_numpy(np.asarray(tris, np.uint32)),
        )
        # one atlas, faces stacked vertically, each padded by a replicated border so
        # that bilinear lookups at a face's edge never read its neighbour
        light = np.array([0.3, 0.5, 0.81])
        tiles = [
            cv2.copyMakeBorder(
                f.texture * (ambient + (1 - ambient) * abs(float(f.normal @ light))),
                _PAD,
                _PAD,
                _PAD,
                _PAD,
                cv2.BORDER_WRAP if f.flow_m_s else cv2.BORDER_REPLICATE,
            )
            for f in faces
        ]
        heights = [tile.shape[0] for tile in tiles]
        self._row0 = (np.cumsum([0] + heights[:-1]) + _PAD).astype(np.float32)
        atlas = np.zeros(
            (sum(heights), max(tile.shape[1] for tile in tiles)), np.float32
        )
        for tile, r0 in zip(tiles, self._row0, strict=True):
            atlas[int(r0) - _PAD : int(r0) - _PAD + tile.shape[0], : tile.shape[1]] = (
                tile
            )
        if atlas.shape[0] >= 32767 or atlas.shape[1] >= 32767:
            raise ValueError(
                f"texture atlas {atlas.shape} too large: raise SceneConfig.texel_m"
            )
        self._atlas = atlas
        self._levels = [atlas] + [
            cv2.GaussianBlur(atlas, (0, 0), 0.45 * 2**k)
            for k in range(1, mip_levels + 1)
        ]
        # per triangle: texel size (metres) and the face's normal, for the footprint
        self._texel = np.repeat(
            [
                max(f.size_m[0] / f.texture.shape[1], f.size_m[1] / f.texture.shape[0])
                for f in faces
            ],
            2,
        ).astype(np.float32)
        self._normal = np.repeat([f.normal for f in faces], 2, axis=0).astype(
            np.float32
        )
        # atlas coordinates of each triangle's three vertices (texel centres at
        # integers)
        corners = []
        for f, r0 in zip(faces, self._row0, strict=True):
            h, w = f.texture.shape
            a, b, d, c = (
                np.array(x, np.float32) + [_PAD - 0.5, r0 - 0.5]
                for x in ((0, 0), (w, 0), (w, h), (0, h))
            )
            corners += [[a, b, d], [a, d, c]]
        tri = np.asarray(corners, np.float32)  # (T, 3, 2)
        # scrolling faces: texels per second along u, and the face's width in texels
        self._flow = np.repeat(
            [f.flow_m_s * f.texture.shape[1] / f.size_m[0] for f in faces], 2
        ).astype(np.float32)
        self._width = np.repeat([f.texture.shape[1] for f in faces], 2).astype(
            np.float32
        )
        self._tex0, self._tex_du, self._tex_dv = (
            tri[:, 0],
            tri[:, 1] - tri[:, 0],
            tri[:, 2] - tri[:, 0],
        )
        self._bearings: dict = {}

    def _bearings_of(self, model: CameraModel) -> np.ndarray:
        key = hash(
            (
                model.width,
                model.height,
                model.K.tobytes(),
                model.distortion_coeffs.tobytes(),
            )
        )
        if key not in self._bearings:
            self._bearings[key] = unproject(model, pixel_grid(model)).astype(np.float32)
        return self._bearings[key]

    def _sub_bearings_of(self, model: CameraModel) -> np.ndarray:
        """(4, H*W, 3) bearings at the 4 sub-pixel offsets (+-1/4 px) of every pixel."""
        key = (
            "sub",
            hash(
                (
                    model.width,
                    model.height,
                    model.K.tobytes(),
                    model.distortion_coeffs.tobytes(),
                )
            ),
        )
        if key not in self._bearings:
            grid = pixel_grid(model)
            self._bearings[key] = np.stack(
                [
                    unproject(model, grid + offset).astype(np.float32)
                    for offset in (
                        (-0.25, -0.25),
                        (0.25, -0.25),
                        (-0.25, 0.25),
                        (0.25, 0.25),
                    )
                ]
            )
        return self._bearings[key]

    def cast(self, world_from_cam: np.ndarray, bearings_cam: np.ndarray) -> np.ndarray:
        """(N,) distance along unit bearings (N, 3) from the camera to the first
        surface."""
        rays = np.empty((len(bearings_cam), 6), np.float32)
        rays[:, :3] = world_from_cam[:3, 3]
        rays[:, 3:] = bearings_cam @ world_from_cam[:3, :3].T
        hit = self._scene.cast_rays(self._o3d.core.Tensor.from_numpy(rays))
        return hit["t_hit"].numpy().astype(np.float64)

    def _lookup(self, tex: np.ndarray, lod: np.ndarray | None) -> np.ndarray:
        """Atlas values (N,) at atlas coordinates (N, 2); `lod` (N,) the level of
        detail of each (None: the full texture)."""
        n, cols = len(tex), 1024  # remap wants both map sides below 32767

        def remap(atlas: np.ndarray, where: np.ndarray) -> np.ndarray:
            m = len(where)
            padded = np.zeros((-(-m // cols) * cols, 2), np.float32)
            padded[:m] = where
            return cv2.remap(
                atlas,
                padded.reshape(-1, cols, 2),
                None,
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            ).ravel()[:m]

        if lod is None:
            return remap(self._atlas, tex)
        value = np.zeros(n, np.float32)
        for k, atlas in enumerate(self._levels):
            weight = np.clip(1 - np.abs(lod - k), 0, 1)
            if k == len(self._levels) - 1:
                weight[lod > k] = 1
            use = np.flatnonzero(weight > 0)
            if len(use):
                value[use] += weight[use] * remap(atlas, tex[use])
        return value

    def _shade(
        self, rays: np.ndarray, t: float = 0.0, pixel_rad: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast rays (N, 6) at time t (seconds, for scrolling textures) from pixels
        `pixel_rad` wide: intensity (N,), distance (N,), face index (N,)."""
        hit = self._scene.cast_rays(self._o3d.core.Tensor.from_numpy(rays))
        dist = hit["t_hit"].numpy()
        valid = np.isfinite(dist)
        tri = hit["primitive_ids"].numpy().astype(np.int64)
        tri[~valid] = 0
        bary = hit["primitive_uvs"].numpy()  # weights of the 2nd and 3rd vertex
        tex = (
            self._tex0[tri]
            + bary[:, :1] * self._tex_du[tri]
            + bary[:, 1:] * self._tex_dv[tri]
        )
        flow = self._flow[tri]
        moving = valid & (flow != 0)
        if moving.any():
            u0 = _PAD - 0.5  # a face's first texel column starts here in the atlas
            width = self._width[tri[moving]]
            tex[moving, 0] = u0 + np.mod(tex[moving, 0] - u0 - flow[moving] * t, width)
        lod = None
        if len(self._levels) > 1 and pixel_rad > 0:
            direction = rays[:, 3:] / np.linalg.norm(rays[:, 3:], axis=1, keepdims=True)
            incidence = np.abs(np.sum(direction * self._normal[tri], axis=1))
            footprint = (
                np.where(valid, dist, 0) * pixel_rad / np.maximum(incidence, 0.05)
            )
            lod = np.log2(np.maximum(footprint / self._texel[tri], 1.0))
        value = self._lookup(tex, lod)
        value[~valid] = 0
        if self._sky is not None and not valid.all():
            up = rays[~valid, 5] / np.linalg.norm(rays[~valid, 3:], axis=1)
            horizon, zenith = self._sky
            value[~valid] = horizon + (zenith - horizon) * np.clip(up, 0, 1)
        return value, np.where(valid, dist, np.inf), np.where(valid, tri // 2, -1)

    def _rays(
        self, world_from_cam: np.ndarray, bearings: np.ndarray, rows: np.ndarray
    ) -> np.ndarray:
        """Rays (N, 6) of bearings (N, 3); `world_from_cam` is one pose (4, 4) or one
        per image row (H, 4, 4) (rolling shutter), `rows` (N,) the bearings' rows."""
        rays = np.empty((len(bearings), 6), np.float32)
        if world_from_cam.ndim == 2:
            rays[:, :3] = world_from_cam[:3, 3]
            rays[:, 3:] = bearings @ world_from_cam[:3, :3].T.astype(np.float32)
            return rays
        poses = world_from_cam[rows].astype(np.float32)
        rays[:, :3] = poses[:, :3, 3]
        rays[:, 3:] = np.einsum("nij,nj->ni", poses[:, :3, :3], bearings)
        return rays

    def render(
        self, model: CameraModel, world_from_cam: np.ndarray, t: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free intensity (H, W) float32 and ray depth along the bearing (H, W),
        metres.

        `world_from_cam` is the camera pose (4, 4), or one pose per image row
        (H, 4, 4): a rolling shutter images each row at its own time; `t` (seconds)
        is the time scrolling textures (surf) are shown at. One ray per
        pixel centre; pixels on silhouettes (where the face changes) are re-rendered
        as the mean of 4 sub-pixel rays, as a lens and a sensor pixel's area would
        blur them: aliased staircase edges make false corners that slide.
        """
        shape = (model.height, model.width)
        if world_from_cam.ndim == 3 and len(world_from_cam) != model.height:
            raise ValueError(f"{len(world_from_cam)} row poses for {model.height} rows")
        rows = np.repeat(np.arange(model.height), model.width)
        pixel_rad = 1.0 / float(model.K[0, 0])
        value, dist, face = self._shade(
            self._rays(world_from_cam, self._bearings_of(model), rows), t, pixel_rad
        )
        face = face.reshape(shape)
        edge = np.zeros(shape, bool)
        edge[:, :-1] |= face[:, :-1] != face[:, 1:]
        edge[:-1, :] |= face[:-1, :] != face[1:, :]
        near_edge = (
            cv2.dilate(edge.astype(np.uint8), np.ones((3, 3), np.uint8))
            .astype(bool)
            .ravel()
        )
        if near_edge.any():
            idx = np.flatnonzero(near_edge)
            sub = self._sub_bearings_of(model)[:, idx].reshape(-1, 3)
            sub_rows = np.tile(rows[idx], 4)
            sub_rays = self._rays(world_from_cam, sub, sub_rows)
            samples = self._shade(sub_rays, t, pixel_rad)[0]
            value[idx] = samples.reshape(4, -1).mean(axis=0)
        return value.reshape(shape), dist.reshape(shape)


def add_sensor_noise(
    image: np.ndarray, sigma: float, rng: np.random.Generator
) -> np.ndarray:
    """Gaussian read noise and 8-bit quantization."""
    noisy = image + rng.standard_normal(image.shape, dtype=np.float32) * sigma
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
