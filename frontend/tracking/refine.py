"""Drift-free refinement of tracked points against their anchor images.

Frame-to-frame KLT assumes a patch only translates; under rotation and perspective it
converges a fraction of a pixel off, and the offsets add up along a track (on the
simulator's ground truth: about 0.5 px per 5 degrees of in-plane rotation). Here each
feature's patch is cut from the image the track was born in, warped by the local
affine of the anchor -> current homography (fitted in normalized coordinates, so lens
distortion is handled), and laid into a mosaic of patches; one single-level KLT call
then aligns all patches with the current image, starting at the frame-to-frame result.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..camera import project, undistort_points
from ..types import CameraModel
from .klt import KltConfig

PATCH_PX = 15
"""Mosaic cell side: the single-level KLT reads the mosaic only at each cell's centre,
in its window plus one pixel for the bilinear weights and one for the derivatives,
so a cell holds windows up to PATCH_PX - 4 pixels."""
STEP_PX = 2.0  # finite-difference step for the local affine, pixels
USE_NEIGHBOURS = True  # big anchor groups' affines from neighbours (refine without
# `composed`)


def _homography(
    xy_anchor: np.ndarray, xy_now: np.ndarray, focal_px: float
) -> np.ndarray:
    if len(xy_anchor) < 8:
        return np.eye(3)
    H, _ = cv2.findHomography(xy_anchor, xy_now, cv2.RANSAC, 3.0 / focal_px)
    return H if H is not None else np.eye(3)


def local_affines(
    model: CameraModel,
    uv_anchor: np.ndarray,
    H: np.ndarray,
    group: np.ndarray | None = None,
) -> np.ndarray:
    """(N, 2, 2) Jacobians of anchor pixel -> current pixel through undistort, H,
    distort. H is one (3, 3) homography, or (G, 3, 3) with `group` (N,) the index
    of each point's; the undistortion and projection run once for all points."""
    n = len(uv_anchor)
    if group is None:
        H, group = H[None], np.zeros(n, np.intp)
    probes = np.concatenate(
        [uv_anchor, uv_anchor + [STEP_PX, 0], uv_anchor + [0, STEP_PX]]
    )
    xy = undistort_points(model, probes).reshape(3, n, 2)  # (probe, point, 2)
    by_group = np.empty((3, n, 3))
    for g, H_g in enumerate(H):
        sel = group == g
        m = int(sel.sum())
        rays = np.hstack([xy[:, sel].reshape(3 * m, 2), np.ones((3 * m, 1))])
        by_group[:, sel] = (rays @ H_g.T).reshape(3, m, 3)
    mapped = by_group.reshape(3 * n, 3)
    uv = project(model, mapped / mapped[:, 2:])
    base, du, dv = uv[:n], uv[n : 2 * n], uv[2 * n :]
    return np.stack([(du - base) / STEP_PX, (dv - base) / STEP_PX], axis=2)


def _small_group_affines(
    model: CameraModel,
    uv_anchor: np.ndarray,
    uv_now: np.ndarray,
    group: np.ndarray,
    focal: float,
) -> np.ndarray:
    """`local_affines` of each anchor group's fitted homography, for points (N, 2)
    of several small groups at once."""
    n = len(uv_anchor)
    xy = undistort_points(model, np.concatenate([uv_anchor, uv_now]))
    xy_anchor, xy_now = xy[:n], xy[n:]
    ids, index = np.unique(group, return_inverse=True)
    H = np.stack(
        [_homography(xy_anchor[index == g], xy_now[index == g], focal)
         for g in range(len(ids))]
    )  # fmt: skip
    return local_affines(model, uv_anchor, H, index)


def neighbour_affines(
    uv_anchor: np.ndarray,
    uv_now: np.ndarray,
    num_neighbours: int = 10,
    groups: np.ndarray | None = None,
) -> np.ndarray | None:
    """(N, 2, 2) local affines from each point's nearest neighbours (robust
    reweighting).

    With `groups`, neighbours come from the same group only (each group needs more than
    `num_neighbours` points): groups sit 1e6 px apart along a third KD-tree axis.
    """
    n = len(uv_anchor)
    if n < num_neighbours + 1:
        return None
    from scipy.spatial import cKDTree

    keys = uv_anchor if groups is None else np.column_stack([uv_anchor, groups * 1e6])
    _, nb = cKDTree(keys).query(keys, num_neighbours + 1)
    src = uv_anchor[nb] - uv_anchor[:, None]  # (N, K+1, 2), first: the point itself
    dst = uv_now[nb] - uv_now[:, None]
    sx, sy = src[..., 0], src[..., 1]  # (N, K+1) each
    dx, dy = dst[..., 0], dst[..., 1]
    # weighted least squares dst = A src, then Cauchy reweighting: the 2x2 normal
    # equations' entries per point are weighted sums of these products, one batched
    # product for all of them (einsum and a batched solve cost 4x more at these sizes)
    products = np.stack(
        [sx * sx, sx * sy, sy * sy, sx * dx, sy * dx, sx * dy, sy * dy], 2
    )
    w = np.ones((n, 1, src.shape[1]))
    A = np.empty((n, 2, 2))
    for last in (False, True):
        a, b, c, bx, by, cx, cy = np.matmul(w, products)[:, 0].T
        a, c = a + 1e-6, c + 1e-6
        det = a * c - b * b
        A[:, 0, 0] = (c * bx - b * by) / det  # first row of A
        A[:, 0, 1] = (a * by - b * bx) / det
        A[:, 1, 0] = (c * cx - b * cy) / det  # second row
        A[:, 1, 1] = (a * cy - b * cx) / det
        if last:
            break
        ex = A[:, None, 0, 0] * sx + A[:, None, 0, 1] * sy - dx
        ey = A[:, None, 1, 0] * sx + A[:, None, 1, 1] * sy - dy
        w = (1.0 / (1.0 + (ex * ex + ey * ey) / 0.25))[:, None, :]  # scale 0.5 px
    return A


def compose_affines(
    affines: np.ndarray, uv_prev: np.ndarray, uv_now: np.ndarray
) -> np.ndarray:
    """Each track's anchor -> current local affine (N, 2, 2), carried one frame on:
    `affines` (anchor -> previous) times the frame-to-frame affine from the track's
    neighbours among all tracks (`neighbour_affines`: every track is in both frames,
    whatever its anchor). Unchanged with too few tracks for neighbours."""
    step = neighbour_affines(uv_prev, uv_now)
    return affines if step is None else np.einsum("nij,njk->nik", step, affines)


class AnchorImages:
    """Images by frame index (the tracks' anchor images and the previous frame), each
    copied once into a slot of one atlas image, so that every track's warped birth
    patch comes out of a single `cv2.remap` of the atlas (one `warpAffine` call per
    patch cost ~8 us each, 170 a frame). `cv2.remap` reads coordinates as 16-bit
    integers, so the atlas stays within 32767 px a side; images beyond its slots are
    held apart and their patches warped one by one."""

    LIMIT_PX = 32766  # remap wants its source and maps below SHRT_MAX a side
    MAX_PATCHES = LIMIT_PX // PATCH_PX  # patches per remap call (its maps' rows)

    def __init__(self) -> None:
        self.slots: dict[int, int] = {}  # frame -> slot
        self.apart: dict[int, np.ndarray] = {}  # frames without a slot
        self.atlas: np.ndarray | None = None
        self.shape = (0, 0)  # each image's (h, w)
        self.capacity = 0  # slots
        self.free: list[int] = []

    def origin(self, slot):
        """(x0, y0) of a slot's top-left pixel, or of an array of slots' (arrays):
        down a column, then the next."""
        assert self.atlas is not None
        h, w = self.shape
        col, row = divmod(slot, self.LIMIT_PX // h)
        return col * w, row * h

    def _grow(self, shape: tuple[int, int]) -> None:
        h, w = shape
        per_col, cols = self.LIMIT_PX // h, self.LIMIT_PX // w
        old = self.capacity
        new = min(max(16, 2 * old), per_col * cols)
        if new <= old:
            return
        atlas = np.zeros(
            (min(new, per_col) * h, -(-new // per_col) * w), np.uint8
        )  # fmt: skip
        if self.atlas is not None:
            atlas[: self.atlas.shape[0], : self.atlas.shape[1]] = self.atlas
        self.atlas, self.shape, self.capacity = atlas, shape, new
        self.free = sorted(set(range(old, new)) | set(self.free), reverse=True)

    def __setitem__(self, frame: int, image: np.ndarray) -> None:
        if self.atlas is not None and image.shape != self.shape:
            raise ValueError(f"image {image.shape} in an atlas of {self.shape}")
        self.pop(frame)
        if not self.free:
            self._grow(image.shape[:2])
        if not self.free:
            self.apart[frame] = image
            return
        slot = self.free.pop()
        x0, y0 = self.origin(slot)
        h, w = self.shape
        self.atlas[y0 : y0 + h, x0 : x0 + w] = image  # type: ignore[index]
        self.slots[frame] = slot

    def __getitem__(self, frame: int) -> np.ndarray:
        if frame in self.apart:
            return self.apart[frame]
        x0, y0 = self.origin(self.slots[frame])
        h, w = self.shape
        return self.atlas[y0 : y0 + h, x0 : x0 + w]  # type: ignore[index]

    def __contains__(self, frame: object) -> bool:
        return frame in self.slots or frame in self.apart

    def __len__(self) -> int:
        return len(self.slots) + len(self.apart)

    def pop(self, frame: int) -> None:
        self.apart.pop(frame, None)
        if frame in self.slots:
            self.free.append(self.slots.pop(frame))

    def retain(self, frames: set[int]) -> None:
        """Forget every image but those of `frames`."""
        for frame in [f for f in [*self.slots, *self.apart] if f not in frames]:
            self.pop(frame)

    @classmethod
    def of(cls, images: dict[int, np.ndarray]) -> AnchorImages:
        out = cls()
        for frame, image in images.items():
            out[frame] = image
        return out


def _mosaic(
    images: AnchorImages,
    anchors: np.ndarray,
    uv_anchor: np.ndarray,
    affines: np.ndarray,
    shape: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray]:
    """Warped anchor patches on a grid; returns the mosaic and each patch's centre."""
    h, w = shape
    n = len(anchors)
    cols = w // PATCH_PX
    mosaic = np.zeros(shape, np.uint8)
    half = PATCH_PX // 2
    rows, cols_ = np.divmod(np.arange(n), cols)
    centres = np.column_stack([cols_ * PATCH_PX + half, rows * PATCH_PX + half]).astype(
        float
    )
    n_rows = -(-n // cols)
    cells = np.zeros((n_rows * cols, PATCH_PX, PATCH_PX), np.uint8)
    # cell pixel (x, y) shows the anchor image at uv0 + A^-1 ((x, y) - half): the
    # anchor patch as seen now; clamped to its image (= BORDER_REPLICATE)
    a, b, c, d = (affines[:, i, j] for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)))
    det = a * d - b * c
    inv = np.stack([d, -b, -c, a], axis=1) / det[:, None]  # (N, 4), row-major
    inv[~np.isfinite(inv).all(axis=1)] = [1.0, 0.0, 0.0, 1.0]  # singular: unwarped
    grid = np.arange(PATCH_PX, dtype=float) - half
    gx, gy = grid[None, None, :], grid[None, :, None]
    mx = (
        uv_anchor[:, 0, None, None]
        + inv[:, 0, None, None] * gx
        + inv[:, 1, None, None] * gy
    )
    my = (
        uv_anchor[:, 1, None, None]
        + inv[:, 2, None, None] * gx
        + inv[:, 3, None, None] * gy
    )
    slot = np.array([images.slots.get(a_, -1) for a_ in anchors.tolist()])
    in_atlas = np.flatnonzero(slot >= 0)
    if len(in_atlas):
        assert images.atlas is not None
        ih, iw = images.shape  # the anchor images' size
        x0, y0 = images.origin(slot[in_atlas])
        ax = np.clip(mx[in_atlas], 0, iw - 1) + x0[:, None, None]
        ay = np.clip(my[in_atlas], 0, ih - 1) + y0[:, None, None]
        step = images.MAX_PATCHES
        for s0 in range(0, len(in_atlas), step):
            part = slice(s0, s0 + step)
            k = len(in_atlas[part])
            got = cv2.remap(
                images.atlas,
                ax[part].astype(np.float32).reshape(k * PATCH_PX, PATCH_PX),
                ay[part].astype(np.float32).reshape(k * PATCH_PX, PATCH_PX),
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_REPLICATE,
            )
            cells[in_atlas[part]] = got.reshape(k, PATCH_PX, PATCH_PX)
    # images held apart (an atlas at its size limit): one warpAffine per patch
    offsets = half - np.einsum("nij,nj->ni", affines, uv_anchor)
    Ms = np.concatenate([affines, offsets[:, :, None]], axis=2)
    size = (PATCH_PX, PATCH_PX)
    for i in np.flatnonzero(slot < 0).tolist():
        cv2.warpAffine(
            images[int(anchors[i])],
            Ms[i],
            size,
            dst=cells[i],
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
    block = cells.reshape(n_rows, cols, PATCH_PX, PATCH_PX).transpose(0, 2, 1, 3)
    mosaic[: n_rows * PATCH_PX, : cols * PATCH_PX] = block.reshape(
        n_rows * PATCH_PX, cols * PATCH_PX
    )
    return mosaic, centres


def capacity(shape: tuple[int, int]) -> int:
    """How many patches one mosaic holds."""
    return (shape[0] // PATCH_PX) * (shape[1] // PATCH_PX)


def _group_affines(
    model: CameraModel, anchors: np.ndarray, uv_anchor: np.ndarray, uv_now: np.ndarray
) -> np.ndarray:
    """(N, 2, 2) anchor -> current affines from each track's anchor group: fitted to
    same-anchor neighbours in a big group (> 10), else the group's homography."""
    n = len(anchors)
    affines = np.empty((n, 2, 2))
    groups, inverse, counts = np.unique(
        anchors, return_inverse=True, return_counts=True
    )
    big = counts[inverse] > 10  # enough same-anchor neighbours for a local affine fit
    if USE_NEIGHBOURS and big.any():
        affines[big] = neighbour_affines(
            uv_anchor[big], uv_now[big], groups=inverse[big]
        )
    small = np.flatnonzero(~big if USE_NEIGHBOURS else np.ones(n, bool))
    if len(small):  # small groups: the local affine of a fitted homography
        affines[small] = _small_group_affines(
            model, uv_anchor[small], uv_now[small], inverse[small], float(model.K[0, 0])
        )
    return affines


def refine(
    klt: KltConfig,
    model: CameraModel,
    images: AnchorImages | dict[int, np.ndarray],
    image: np.ndarray,
    anchors: np.ndarray,
    uv_anchor: np.ndarray,
    uv_now: np.ndarray,
    window_px: int = 11,
    composed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Refined positions (N, 2), success (N,) and KLT residual (N,) of points in
    `image`.

    A small window (11 px) keeps patches off nearby occlusion edges, which pull them.
    Each patch is warped by `composed` (N, 2, 2: the anchor -> current affines
    `compose_affines` carries along each track). Without it, tracks of a big anchor
    group (> 10) take the affine fitted to their same-anchor neighbours' anchor ->
    current moves, the others their group's homography (the identity below 8
    points), the frontend's earlier way: less accurate against the renderer's truth
    and in ATE (scripts/bench_tracks.py, scripts/bench_vio.py --against;
    docs/log/2026-12-24-speed-sessions-7-21.md).
    """
    n = len(anchors)
    out, ok = uv_now.copy(), np.zeros(n, bool)
    residual = np.full(n, np.inf)
    if n == 0:
        return out, ok, residual
    if composed is not None:
        affines = np.array(composed, float)
    else:
        affines = _group_affines(model, anchors, uv_anchor, uv_now)
    window = min(window_px, PATCH_PX - 4)
    criteria = (
        cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
        klt.max_iterations,
        klt.epsilon,
    )
    if not isinstance(images, AnchorImages):
        images = AnchorImages.of(images)
    per_mosaic = capacity(image.shape)
    for start in range(0, n, per_mosaic):
        s = slice(start, min(n, start + per_mosaic))
        mosaic, centres = _mosaic(
            images, anchors[s], uv_anchor[s], affines[s], image.shape
        )
        start_px = uv_now[s].astype(np.float32).reshape(-1, 1, 2).copy()
        p1, st, err = cv2.calcOpticalFlowPyrLK(
            mosaic,
            image,
            centres.astype(np.float32).reshape(-1, 1, 2),
            start_px,
            winSize=(window, window),
            maxLevel=0,
            criteria=criteria,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
        out[s] = p1.reshape(-1, 2)
        ok[s] = st.ravel() == 1
        residual[s] = err.ravel()
    return out, ok, residual
