"""Videos with an embedded IMU -> ASL folder: GoPro GPMF (HERO5 and later).

Checked on a real file: only a GoPro HERO5 Black (firmware v2.00, on a Karma drone:
`../shared/data/real/gopro_karma/karma.mp4`). The telemetry is read by gyroflow's
`telemetry-parser` (github.com/AdrianEddy/telemetry-parser, MIT/Apache-2.0; its
Python binding `Parser(path).telemetry()` returns one mapping of GPMF groups per
metadata payload, with the raw integer samples, SCAL, TICK/STMP and TSMP). That
parser also reads Sony, Insta360, DJI, Blackmagic, RED, CAMM and others; mobivio
imports GoPro only and refuses the rest with one line (their axes and clocks are
not checked here). GoPro models and what their IMU axis order comes from:

- HERO5 Black / Session: stored order Z,X,Y (gpmf-parser README, "HERO5 Black and
  Session": `ACCL`/`GYRO` "Data order Z,X,Y"; the accelerometer stream's own name
  says "up/down, right/left, forward/back"). Tested on karma.mp4.
- HERO6 Black, HERO7 Black: stored order Y,-X,Z (README, "HERO6 Black Adds and
  Changes"; HERO7 Black "supports all HERO6 metadata"). Untested.
- Any other model (HERO7 Silver, HERO8 and later, MAX, Fusion): refused, as the
  order the file states (ORIN/MTRX) is not checked here.

IMU frame (written as imu0, the body): GoPro's documented axes X, Y, Z ("IMU
Orientation Uses These Axis Labels", readmegfx/CameraIMUOrientationSM.png of
github.com/gopro/gpmf-parser, right-handed): seen from behind the camera (its
screen), X points left, Y back (out of the screen, against the lens), Z up. A
level camera at rest reads about +9.81 m/s^2 on Z. The camera (OpenCV: x right,
y down, z along the lens) is then x = -X, y = -Z, z = -Y, so body_from_cam has the
columns (-1, 0, 0), (0, 0, -1), (0, -1, 0); translation 0 (unknown, a few cm), td 0
(unknown).

Units: `GYRO` / its SCAL -> rad/s, `ACCL` / its SCAL -> m/s^2 (raw specific force,
gravity included; a unit of "g" is multiplied by 9.80665).

Time: each payload's samples are spread evenly between the payload's stamp (`STMP`
in microseconds where the camera writes it, else the deprecated `TICK` in ms) and
the next payload's stamp of the same stream; the last payload gets the mean sample
interval of the others. Time 0 is the first payload's stamp, taken as the first
video frame (gpmf-parser README: GPMF timing is relative to the MP4's tracks,
which start together; telemetry-parser's own `normalized_imu` also puts the first
gyro sample at 0 ms). That parser's `normalized_imu` is not used: it gives every
sample one mean interval over the whole clip and puts accelerometer sample j of a
payload beside gyro sample j (the 200 Hz stream squeezed into the 400 Hz stamps).
The accelerometer is interpolated linearly onto the gyro's stamps (`phone.one_clock`).
Each stream's own stamp is used (on karma.mp4 the gyro's payloads
span 986 or 1004 ms for 392 or 399 samples: 397.6 Hz in both, so the samples are
evenly spaced across payload boundaries, 2.514-2.518 ms). The data README measures
t_imu ~= t_cam - 15 ms on that clip; td stays 0 (unknown) here, estimating it is
calibration's job.

Frames: decoded by OpenCV (FFmpeg), grey, stamped with the container's per-frame
time (`CAP_PROP_POS_MSEC`, so a variable frame rate is kept).

Per-frame metadata, written when present and used by nothing in mobivio yet (they
are recorded for later use: exposure for blur and exposure compensation,
temperature for bias, GPS as a scale check): `SHUT` exposure time and `ISOG`/`ISOE`
gain (frame i <-> sample i, GoPro's "per frame exposure metadata") as
`cam0/exposure.csv`; the IMU temperature `TMPC` (one per payload) as
`imu0/temperature.csv`; `GPS5` (lat, lon, alt, 2D and 3D speed, scaled by its SCAL)
as `gps0/data.csv` (karma.mp4 has no GPS5: written from the documented layout,
tested on a synthetic payload only).

Electronic stabilisation: refused (the image no longer moves rigidly with the
gyro). Two checks: the metadata (`EISA` other than "N"/"N/A", or `EISE` "Y"; for the
HERO5 telemetry-parser reads it from the MP4's SETT box), and the images
(`stabilisation_check`): over the frame intervals where the gyro turns faster than
0.1 rad/s, the rotation of tracked features (bearings through the calibration,
rotation-only fit) must be at least half the gyro's. Too little gyro rotation to
tell is reported, not refused.

Calibration: `--lens` takes a gyroflow lens profile (JSON: `fisheye_params
.camera_matrix` and `.distortion_coeffs` when `use_opencv_fisheye`, at
`calib_dimension`), scaled to the video's size; OpenCV fisheye is mobivio's
`equidistant`. Without one the intrinsics are a stated guess (equidistant, fx = fy
= 0.647 x width as in the HERO5 Medium profile, centre of the image, no
distortion); the import warns and cam0/sensor.yaml says `calibration: guessed`.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..errors import InputError, MissingInputError
from ..types import CameraCalibration, CameraModel, DistortionModel
from .asl_stream import AslStats, AslStreamWriter
from .euroc import asl_dir
from .kalibr import read_camchain
from .phone import VIDEO_SUFFIXES, one_clock
from .video_frames import video_frames

logger = logging.getLogger(__name__)

BODY_FROM_CAM = np.array(
    [[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]]
)  # GoPro axes (X left, Y back, Z up) from OpenCV camera axes; see the module doc

AXIS_ORDER = {
    # model substring -> for each of X, Y, Z: (stored channel, sign)
    "HERO5": ((1, 1.0), (2, 1.0), (0, 1.0)),  # stored Z,X,Y
    "HERO6": ((1, -1.0), (0, 1.0), (2, 1.0)),  # stored Y,-X,Z
    "HERO7 Black": ((1, -1.0), (0, 1.0), (2, 1.0)),
}
"""GoPro IMU axis orders (gpmf-parser README); only HERO5 is tested on a real file."""

GUESS_FOCAL_PER_WIDTH = 0.647
"""fx / width of the HERO5 Black Medium profile (1748.3 / 2704): the guess used
when no lens profile is given."""

STAB_MIN_RATE = 0.1  # rad/s: frame intervals where the gyro turns faster are compared
STAB_MIN_INTERVALS = 10  # fewer such intervals: the check cannot tell
STAB_MIN_RATIO = 0.5  # image rotation / gyro rotation below this: stabilised

_TICK = "0x5449434b"
_ISOG = "0x49534f47"
_EISA = "0x45495341"
_EISE = "0x45495345"
_VFOV = "0x56464f56"


@dataclass
class Telemetry:
    """What a camera's metadata track holds, in mobivio's units and IMU frame."""

    camera: str
    model: str
    gyro_ns: np.ndarray
    gyro: np.ndarray  # (N, 3) rad/s, GoPro axes X, Y, Z
    accel_ns: np.ndarray
    accel: np.ndarray  # (M, 3) m/s^2
    exposure_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    iso: np.ndarray = field(default_factory=lambda: np.zeros(0))
    temperature: tuple[np.ndarray, np.ndarray] | None = None  # (ns, deg C)
    gps: tuple[np.ndarray, np.ndarray] | None = None  # (ns, (K, 5))
    eis: str | None = None
    lens_mode: str | None = None
    gyro_payload_spans_ms: list[float] = field(default_factory=list)


def _number(value: Any) -> float | None:
    if isinstance(value, list):
        value = value[0] if value else None
    return float(value) if isinstance(value, (int, float)) else None


def _stamp_us(group: dict, payload: dict) -> float | None:
    """The stream's payload stamp in microseconds: STMP, else TICK (ms)."""
    for source in (group, payload.get("Default", {})):
        if isinstance(source.get("TimestampUs"), (int, float)):
            return float(source["TimestampUs"])
    for source in (group, payload.get("Default", {})):
        tick = _number(source.get(_TICK))
        if tick is not None:
            return tick * 1000.0
    return None


def _spread(
    starts_us: list[float],
    counts: list[int],
    where: str,
    span_us: float | None = None,
) -> np.ndarray:
    """Sample times (us) of a stream: each payload's samples evenly between its
    stamp and the next payload's; the last payload at the mean interval (a stream
    in one payload: spread over `span_us`, the payload duration, when given)."""
    starts = np.asarray(starts_us, float)
    n = np.asarray(counts, int)
    if np.any(np.diff(starts) <= 0):
        k = int(np.flatnonzero(np.diff(starts) <= 0)[0])
        raise InputError(
            f"{where}: payload {k + 1}'s stamp does not follow payload {k}'s; the"
            " metadata track's clock is broken"
        )
    if len(starts) > 1:
        mean = float((starts[-1] - starts[0]) / n[:-1].sum())
    elif span_us is not None:
        mean = span_us / n[0]
    else:
        raise InputError(
            f"{where}: one metadata payload only (a clip under about a second):"
            " the IMU rate cannot be measured; record longer"
        )
    times = []
    for k in range(len(starts)):
        step = (starts[k + 1] - starts[k]) / n[k] if k + 1 < len(starts) else mean
        times.append(starts[k] + step * np.arange(n[k]))
    return np.concatenate(times)


def _vectors(group: dict, order: tuple, where: str) -> np.ndarray:
    data = group.get("Data")
    if not isinstance(data, list) or not data:
        return np.zeros((0, 3))
    try:
        raw = np.array([[d["x"], d["y"], d["z"]] for d in data], float)
    except (TypeError, KeyError):
        raise InputError(f"{where}: samples are not 3-axis vectors") from None
    scale = _number(group.get("Scale")) or 1.0
    unit = str(group.get("Unit", ""))
    factor = 9.80665 if unit == "g" else 1.0
    return np.column_stack([sign * raw[:, ch] for ch, sign in order]) * (factor / scale)


def _axis_order(model: str, where: str) -> tuple:
    for key, order in AXIS_ORDER.items():
        if key in model:
            return order
    raise InputError(
        f"{where}: GoPro {model or '(model not recorded)'}: its IMU axis order is"
        " not known to mobivio (HERO5, HERO6 and HERO7 Black only, from the"
        " gpmf-parser README)"
    )


def _stream(payloads: list[dict], name: str, order: tuple, where: str) -> tuple:
    starts, counts, values = [], [], []
    for payload in payloads:
        group = payload.get(name)
        if not isinstance(group, dict):
            continue
        v = _vectors(group, order, f"{where}: {name}")
        stamp = _stamp_us(group, payload)
        if not len(v):
            continue
        if stamp is None:
            raise InputError(
                f"{where}: {name} payload without a time stamp (STMP or TICK)"
            )
        starts.append(stamp)
        counts.append(len(v))
        values.append(v)
    if not values:
        return np.zeros(0), np.zeros((0, 3)), []
    t = _spread(starts, counts, f"{where}: {name}")
    return t, np.vstack(values), starts


def gopro_telemetry(payloads: list[dict], model: str, where: str) -> Telemetry:
    """`Telemetry` from telemetry-parser's `Parser.telemetry()` list (see the
    module doc); InputError naming what is missing."""
    order = _axis_order(model, where)
    g_us, gyro, g_starts = _stream(payloads, "Gyroscope", order, where)
    if len(gyro) < 2:
        raise InputError(f"{where}: the GPMF track has no gyroscope (GYRO) samples")
    a_us, accel, _ = _stream(payloads, "Accelerometer", order, where)
    if len(accel) < 2:
        raise InputError(f"{where}: the GPMF track has no accelerometer (ACCL) samples")
    t0 = g_starts[0]
    first = payloads[0].get("Default", {})
    if _number(first.get(_TICK)) is not None and "TimestampUs" not in first:
        t0 = min(t0, _number(first.get(_TICK)) * 1000.0)  # type: ignore[operator]

    def ns(us: np.ndarray) -> np.ndarray:
        return np.round((np.asarray(us) - t0) * 1000.0).astype(np.int64)

    tel = Telemetry("GoPro", model, ns(g_us), gyro, ns(a_us), accel)
    tel.gyro_payload_spans_ms = list(np.diff(g_starts) / 1000.0)
    shut: list[float] = []
    iso: list[float] = []
    temps: list[float] = []
    temp_ns: list[float] = []
    gps_rows: list[np.ndarray] = []
    gps_ns: list[tuple[float, int]] = []
    for payload in payloads:
        default = payload.get("Default", {})
        for key in (_EISA, _EISE):
            if isinstance(default.get(key), str):
                tel.eis = f"{'EISA' if key == _EISA else 'EISE'}={default[key]}"
        if isinstance(default.get(_VFOV), str):
            tel.lens_mode = default[_VFOV]
        exp = payload.get("Exposure", {}).get("Data")
        if isinstance(exp, list):
            shut += [float(x) for x in exp]
        gain = payload.get("ISOG", {}).get(_ISOG)
        if isinstance(gain, list):  # ISOG: sensor gain, ISO / 100
            iso += [100.0 * float(x) for x in gain]
        iso_e = payload.get("SensorISO", {}).get("Data")  # ISOE (HERO6+): ISO
        if isinstance(iso_e, list):
            iso += [float(x) for x in iso_e]
        gyro_group = payload.get("Gyroscope", {})
        temp = _number(gyro_group.get("Temperature"))
        stamp = _stamp_us(gyro_group, payload) if gyro_group else None
        if temp is not None and stamp is not None:
            temps.append(temp)
            temp_ns.append(stamp)
        gps = payload.get("GPS", {})
        rows = gps.get("Data")
        gps_stamp = _stamp_us(gps, payload) if gps else None
        if isinstance(rows, list) and rows and gps_stamp is not None:
            scale = gps.get("Scale", 1)
            scale = np.asarray(scale if isinstance(scale, list) else [scale], float)
            values = np.asarray(rows, float)[:, :5] / scale[:5]
            gps_rows.append(values)
            gps_ns.append((gps_stamp, len(values)))
    tel.exposure_s = np.asarray(shut)
    tel.iso = np.asarray(iso)
    if temps:
        tel.temperature = (ns(np.asarray(temp_ns)), np.asarray(temps))
    if gps_rows:
        span = float(np.mean(np.diff(g_starts))) if len(g_starts) > 1 else None
        t = _spread(
            [s for s, _ in gps_ns], [c for _, c in gps_ns], f"{where}: GPS5", span
        )
        tel.gps = (ns(t), np.vstack(gps_rows))
    return tel


def read_telemetry(path: Path) -> Telemetry:
    """Parse a video's metadata track; InputError when it has none or no IMU."""
    try:
        import telemetry_parser
    except ImportError:  # pragma: no cover - a dependency
        raise InputError(
            "reading a camera's IMU needs telemetry-parser: pip install"
            " telemetry-parser"
        ) from None
    try:
        parser = telemetry_parser.Parser(str(path))
    except Exception as exc:  # the binding raises plain exceptions with a message
        raise InputError(
            f"{path}: no camera metadata track telemetry-parser can read ({exc})"
        ) from None
    camera = str(parser.camera or "")
    if not camera:
        raise InputError(f"{path}: no camera metadata track (no embedded IMU)")
    if not camera.startswith("GoPro"):
        raise InputError(
            f"{path}: a {camera} {parser.model or ''} video: mobivio imports the IMU of"
            " GoPro (HERO5-HERO7 Black) videos only; export its IMU to the generic"
            " phone layout instead"
        )
    try:
        payloads = parser.telemetry()
    except Exception:
        raise InputError(f"{path}: the GoPro file has no GPMF metadata") from None
    return gopro_telemetry(
        [p for p in payloads if isinstance(p, dict)], str(parser.model or ""), str(path)
    )


# --- calibration ------------------------------------------------------------


def lens_profile_camera(path: Path, width: int, height: int) -> tuple[CameraModel, str]:
    """(camera model at width x height, profile name) from a gyroflow lens profile."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissingInputError(f"{path}: lens profile not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a gyroflow lens profile (JSON: {exc})") from None
    fisheye = bool(data.get("use_opencv_fisheye"))
    params = data.get("fisheye_params" if fisheye else "calib_params") or {}
    try:
        K = np.asarray(params["camera_matrix"], float).reshape(3, 3)
        dist = np.asarray(params["distortion_coeffs"], float).ravel()
        cw, ch = int(data["calib_dimension"]["w"]), int(data["calib_dimension"]["h"])
    except (KeyError, TypeError, ValueError):
        raise InputError(
            f"{path}: a gyroflow lens profile needs calib_dimension and"
            " fisheye_params (camera_matrix, distortion_coeffs)"
        ) from None
    if not fisheye:
        if len(dist) < 4:
            raise InputError(f"{path}: calib_params.distortion_coeffs needs 4 values")
        model, coeffs = DistortionModel.RADTAN, dist[:4]  # k1 k2 p1 p2
    else:
        if len(dist) != 4:
            raise InputError(f"{path}: fisheye distortion_coeffs needs 4 values")
        model, coeffs = DistortionModel.EQUIDISTANT, dist
    sx, sy = width / cw, height / ch
    if abs(sx / sy - 1) > 0.02:
        raise InputError(
            f"{path}: calibrated at {cw}x{ch}, the video is {width}x{height}: another"
            " aspect ratio (a crop) that scaling cannot map; use the profile of this"
            " video mode"
        )
    # pixel centres at integers: u' + 0.5 = (u + 0.5) * s
    intr = [
        K[0, 0] * sx,
        K[1, 1] * sy,
        (K[0, 2] + 0.5) * sx - 0.5,
        (K[1, 2] + 0.5) * sy - 0.5,
    ]
    cam = CameraModel.from_intrinsics(width, height, intr, model, coeffs)
    return cam, str(data.get("name", Path(path).stem))


def guessed_camera(width: int, height: int) -> CameraModel:
    """The stated guess without a lens profile (see the module doc)."""
    f = GUESS_FOCAL_PER_WIDTH * width
    return CameraModel.from_intrinsics(
        width,
        height,
        [f, f, (width - 1) / 2, (height - 1) / 2],
        DistortionModel.EQUIDISTANT,
        np.zeros(4),
    )


# --- frames and the stabilisation check ---------------------------------------


def _rotation_fit(b1: np.ndarray, b2: np.ndarray) -> np.ndarray | None:
    """R with b2 ~= R b1 (Kabsch on bearings), two passes dropping outliers."""
    keep = np.ones(len(b1), bool)
    R = None
    for _ in range(2):
        if keep.sum() < 8:
            return None
        H = b1[keep].T @ b2[keep]
        U, _, Vt = np.linalg.svd(H)
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
        R = Vt.T @ D @ U.T
        err = np.linalg.norm(b2 - b1 @ R.T, axis=1)
        keep = err <= max(3 * float(np.median(err[keep])), 1e-4)
    return R


class ImageRotation:
    """Frame-to-frame camera rotation from KLT-tracked corners (rotation only: the
    scenes this is for are far; translation only adds a little rotation-like flow)."""

    def __init__(self, camera: CameraModel):
        self.camera = camera
        self.prev: np.ndarray | None = None
        self.prev_ns = 0
        self.intervals: list[tuple[int, int, np.ndarray]] = []  # (ns0, ns1, rotvec)

    def add(self, ns: int, image: np.ndarray) -> None:
        import cv2

        from ..camera import unproject

        small = image
        if self.prev is not None:
            p0 = cv2.goodFeaturesToTrack(self.prev, 300, 0.01, 12)
            if p0 is not None and len(p0) >= 8:
                p1, st, _ = cv2.calcOpticalFlowPyrLK(self.prev, small, p0, None)
                ok = st.ravel() == 1
                if ok.sum() >= 8:
                    b1 = unproject(self.camera, p0.reshape(-1, 2)[ok])
                    b2 = unproject(self.camera, p1.reshape(-1, 2)[ok])
                    R = _rotation_fit(b1, b2)
                    if R is not None:
                        rv, _ = cv2.Rodrigues(R)
                        self.intervals.append((self.prev_ns, ns, rv.ravel()))
        self.prev, self.prev_ns = small, ns


@dataclass(frozen=True)
class StabilisationCheck:
    """Image rotation against the gyro's over the fast frame intervals."""

    intervals: int  # frame intervals with the gyro above STAB_MIN_RATE
    ratio: float  # image rotation / gyro rotation over them (nan if none)
    corr: tuple[float, float, float]  # per camera axis, over all intervals
    decided: bool

    def text(self) -> str:
        if not self.decided:
            return (
                f"not decided: the gyro turns faster than {STAB_MIN_RATE} rad/s in"
                f" {self.intervals} frame intervals only (< {STAB_MIN_INTERVALS})"
            )
        return (
            f"image rotation = {self.ratio:.2f} x the gyro's over {self.intervals}"
            f" fast frame intervals (refused below {STAB_MIN_RATIO})"
        )


def stabilisation_check(
    rot: ImageRotation,
    g_ns: np.ndarray,
    gyro: np.ndarray,
    body_from_cam_rot: np.ndarray = BODY_FROM_CAM,
) -> StabilisationCheck:
    """Compare each interval's image rotation with the integrated gyro, in the
    camera frame (camera angular velocity = -log(R_21) / dt)."""
    t = g_ns * 1e-9
    cam_from_body = body_from_cam_rot.T
    img, gyr, dts = [], [], []
    for ns0, ns1, rv in rot.intervals:
        a, b = ns0 * 1e-9, ns1 * 1e-9
        if a < t[0] or b > t[-1]:
            continue
        grid = np.linspace(a, b, 9)
        w = np.column_stack([np.interp(grid, t, gyro[:, i]) for i in range(3)])
        theta_body = (0.5 * (w[1:] + w[:-1]) * np.diff(grid)[:, None]).sum(axis=0)
        gyr.append(cam_from_body @ theta_body)
        img.append(-rv)
        dts.append(b - a)
    if not img:
        return StabilisationCheck(0, float("nan"), (np.nan,) * 3, False)
    img_a, gyr_a = np.asarray(img), np.asarray(gyr)
    rate = np.linalg.norm(gyr_a, axis=1) / np.maximum(np.asarray(dts), 1e-6)
    fast = rate > STAB_MIN_RATE
    n = int(fast.sum())
    ratio = float("nan")
    if n:
        ratio = float(
            np.linalg.norm(img_a[fast], axis=1).sum()
            / np.linalg.norm(gyr_a[fast], axis=1).sum()
        )
    corr = []
    for i in range(3):
        x, y = img_a[:, i], gyr_a[:, i]
        ok = np.std(x) > 0 and np.std(y) > 0
        corr.append(float(np.corrcoef(x, y)[0, 1]) if ok else float("nan"))
    return StabilisationCheck(n, ratio, tuple(corr), n >= STAB_MIN_INTERVALS)  # type: ignore[arg-type]


# --- the import ---------------------------------------------------------------


@dataclass(frozen=True)
class VideoImport:
    """What one video's import wrote."""

    source: Path
    camera: str
    stats: AslStats
    calibration: str  # "lens profile NAME" or "guessed"
    stabilisation: StabilisationCheck
    warnings: tuple[str, ...]


def is_video(path: Path) -> bool:
    return Path(path).is_file() and Path(path).suffix.lower() in VIDEO_SUFFIXES


def videos_in(folder: Path) -> list[Path]:
    """The videos directly in a folder (a folder of recordings)."""
    if not Path(folder).is_dir():
        return []
    return sorted(p for p in Path(folder).iterdir() if is_video(p))


def _write_csv(path: Path, header: str, ns: np.ndarray, values: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as f:
        f.write(header + "\n")
        for stamp, row in zip(ns, np.atleast_2d(values.T).T, strict=True):
            f.write(f"{int(stamp)}," + ",".join(f"{x:.10g}" for x in row) + "\n")


def _refuse_eis(tel: Telemetry, where: str) -> None:
    if tel.eis is None:
        return
    value = tel.eis.split("=", 1)[1].strip().upper()
    if value not in ("N", "N/A", "NA", "OFF", ""):
        raise InputError(
            f"{where}: electronically stabilised video ({tel.eis}): its image does"
            " not move with the gyro; record with HyperSmooth/EIS off"
        )


def import_video(
    source: Path,
    dest_root: Path,
    lens_path: Path | None = None,
    camchain_path: Path | None = None,
) -> VideoImport:
    """Write one video with embedded IMU (see the module doc) as an ASL folder into
    `dest_root` (an empty folder: the caller makes it atomic). A Kalibr camchain
    (`camchain_path`, e.g. from `mobivio calibrate`) replaces the lens profile, the
    documented axes and td 0 with its cam0 (intrinsics, T_cam_imu,
    timeshift_cam_imu)."""
    import cv2

    source = Path(source)
    where = str(source)
    tel = read_telemetry(source)
    _refuse_eis(tel, where)
    cap = cv2.VideoCapture(str(source))
    if not cap.isOpened():
        raise InputError(f"{source}: OpenCV cannot open this video (codec or file)")
    width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
    height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    n_frames = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    if width <= 0 or height <= 0:
        raise InputError(f"{source}: unreadable video (no frame size)")
    warnings = []
    td_s = 0.0
    body_from_cam = np.eye(4)
    body_from_cam[:3, :3] = BODY_FROM_CAM
    if camchain_path is not None:
        chain = read_camchain(camchain_path)
        model, body_from_cam = chain.cameras[0].model, chain.cameras[0].body_from_cam
        td_s = chain.td_s
        calibration = f"camchain {camchain_path}"
    elif lens_path is not None:
        model, name = lens_profile_camera(lens_path, width, height)
        calibration = f"lens profile {name}"
    else:
        model = guessed_camera(width, height)
        calibration = "guessed"
        warnings.append(
            f"no --lens profile: the intrinsics are a GUESS (equidistant, f ="
            f" {GUESS_FOCAL_PER_WIDTH} x width, no distortion); the sequence is"
            " marked uncalibrated (calibration: guessed in cam0/sensor.yaml)"
        )
    ns, g, a = one_clock(
        (tel.gyro_ns, tel.gyro), (tel.accel_ns, tel.accel), f"{where}: GPMF"
    )
    cam = CameraCalibration("cam0", model, body_from_cam, 0.0)
    rot = ImageRotation(model)
    frame_ns: list[int] = []
    with AslStreamWriter(dest_root, 1) as writer:
        for i in range(len(ns)):
            writer.imu(int(ns[i]), g[i], a[i], f"{where}: IMU sample {i}")
        frames = video_frames(source)
        for stamp, image in tqdm(
            frames, total=n_frames, desc="import", unit="frame", disable=None
        ):
            writer.image(0, stamp, image, f"{where}: frame {len(frame_ns)}")
            frame_ns.append(stamp)
            rot.add(stamp, image)
        if len(frame_ns) < 2:
            raise InputError(f"{source}: unreadable video ({len(frame_ns)} frames)")
        kind = "camchain" if camchain_path is not None else "lens_profile"
        extra = {
            "calibration": "guessed" if calibration == "guessed" else kind,
            "calibration_source": json.dumps(
                calibration
                if lens_path is None or camchain_path is not None
                else f"{calibration} ({lens_path})"
            ),
            "camera": json.dumps(f"{tel.camera} {tel.model}"),
        }
        where_calib = str(camchain_path or lens_path or source)
        stats = writer.finish((cam,), None, td_s, where_calib, None, extra)
    check = stabilisation_check(rot, ns, g, body_from_cam[:3, :3])
    if check.decided and check.ratio < STAB_MIN_RATIO:
        raise InputError(
            f"{source}: the image rotates {check.ratio:.2f} x what the gyro says"
            " (electronic stabilisation such as HyperSmooth or phone EIS); record"
            " with stabilisation off"
        )
    if not check.decided:
        warnings.append(f"stabilisation check {check.text()}")
    asl = asl_dir(dest_root)  # where AslStreamWriter wrote
    f_ns = np.asarray(frame_ns, np.int64)
    if len(tel.exposure_s):
        m = min(len(f_ns), len(tel.exposure_s))
        cols = [tel.exposure_s[:m]]
        header = "#timestamp [ns],exposure_time [s]"
        if len(tel.iso) >= m:
            cols.append(tel.iso[:m])
            header += ",iso"
        _write_csv(
            asl / "cam0" / "exposure.csv", header, f_ns[:m], np.column_stack(cols)
        )
        if m != len(f_ns):
            warnings.append(
                f"{len(tel.exposure_s)} exposure samples for {len(f_ns)} frames:"
                f" the first {m} frames have one (frame i <-> sample i)"
            )
    if tel.temperature is not None:
        _write_csv(
            asl / "imu0" / "temperature.csv",
            "#timestamp [ns],temperature [degC]",
            tel.temperature[0],
            tel.temperature[1][:, None],
        )
    if tel.gps is not None:
        _write_csv(
            asl / "gps0" / "data.csv",
            "#timestamp [ns],latitude [deg],longitude [deg],altitude [m],"
            "speed_2d [m s^-1],speed_3d [m s^-1]",
            tel.gps[0],
            tel.gps[1],
        )
    if tel.lens_mode and lens_path is not None:
        setting = str(json.loads(Path(lens_path).read_text()).get("camera_setting", ""))
        if setting and setting[:1].upper() != tel.lens_mode[:1].upper():
            warnings.append(
                f"the video's lens mode is {tel.lens_mode!r} but the profile is for"
                f" {setting!r}"
            )
    report = {
        "source": str(source),
        "camera": f"{tel.camera} {tel.model}",
        "calibration": calibration,
        "lens_mode": tel.lens_mode,
        "eis": tel.eis,
        "imu_time_zero": "first GPMF payload stamp = first video frame (assumed)",
        "gyro_payload_spans_ms": [round(x, 3) for x in tel.gyro_payload_spans_ms],
        "accel_resampled_onto": "gyro stamps (linear)",
        "stabilisation_check": check.text(),
        "image_vs_gyro_ratio": None if np.isnan(check.ratio) else check.ratio,
        "image_vs_gyro_corr_xyz_cam": [
            None if np.isnan(c) else round(c, 4) for c in check.corr
        ],
        "warnings": warnings,
    }
    (dest_root / "import.json").write_text(json.dumps(report, indent=2) + "\n")
    return VideoImport(
        source, f"{tel.camera} {tel.model}", stats, calibration, check, tuple(warnings)
    )
