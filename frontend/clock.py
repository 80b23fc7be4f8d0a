"""The camera-IMU clock offset td: its sign, its bounds and how it moves.

Kalibr's sign: t_imu = t_cam + td (an image stamped t_cam was exposed at IMU time
t_cam + td; a negative td means late image stamps). Every rule about td lives here:

- its magnitude is below `MAX_ABS_TD_S` wherever it is read or configured (a larger
  value is a unit mistake: milliseconds or nanoseconds written as seconds);
- the prior is the configured value when one is set, else the one the sequence
  states (Kalibr's `timeshift_cam_imu`), else 0 (`prior_td`);
- frames are placed with an estimate at most `max_offset_s` from the prior, and at
  each keyframe the placement moves by under half the interval to the next frame,
  so placed frames keep the cameras' order (`TimeOffset.follow`).

`TimeOffset` carries td through a run, across segments: the value frames are placed
with now, the one each frame was placed with, and the one recorded at each accepted
keyframe (the run's `states.csv` column, which the COLMAP export inverts). The
smoother's td *state* (one variable per keyframe, `backend/vio/td_state.py`) is
what it follows.

Rolling shutter (`RollingShutter`, per camera): a stamp names either the start of
exposure of the first row (`first_row`, Android's SENSOR_TIMESTAMP) or the
mid-exposure of the middle row (`middle_row`); row v of H (the sensor row, i.e. the
distorted pixel's) is exposed, mid-exposure, at

    t_cam + td + (v / H) * readout + exposure / 2     (first_row)
    t_cam + td + (v / H - 0.5) * readout              (middle_row)

in the IMU clock. ASL `sensor.yaml` states it as `rolling_shutter_readout_s`,
`rolling_shutter_stamp` and `exposure_s`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from .errors import InputError

MAX_ABS_TD_S = 1.0
"""|td| is below this, seconds."""

STEP_FRACTION = 0.499
"""td moves by at most this fraction of the interval to the next frame per step."""


def check_td(value: float, where: str, name: str = "td") -> float:
    """`value` as a td in seconds, or a one-line error naming `where`."""
    if not np.isfinite(value) or not abs(value) < MAX_ABS_TD_S:
        raise InputError(
            f"{where}: {name} must be a clock offset in seconds below"
            f" {MAX_ABS_TD_S:g} in magnitude, got {value!r}"
        )
    return float(value)


def prior_td(configured_s: float | None, stated_s: float | None) -> float:
    """The prior td: the configured one when set (0 included), else the sequence's,
    else 0."""
    if configured_s is not None:
        return float(configured_s)
    return float(stated_s) if stated_s is not None else 0.0


class TimeOffset:
    """td from its prior to each frame's placement (see the module docstring).

    The smoother's estimate can jump while a hand-held start settles (measured: by
    42 ms at one keyframe on a phone sequence with TUM-VI room4's motion, 30 Hz); a
    frame placed with it would land before the frame ahead of it. So `follow` moves
    td by under half the interval to the next frame, and every frame up to the next
    keyframe is placed with that one td. The smoother's state is not held back (each
    keyframe's vision pose is tied to its IMU pose over the difference between the
    state and the td its frame was placed with), so the placement catches up within
    a few keyframes.
    """

    def __init__(
        self,
        prior_s: float,
        sigma_s: float,
        estimate: bool,
        max_offset_s: float,
        frame_times: np.ndarray | None = None,
    ):
        """frame_times: cam0's stamps, indexed like the frames' `index` (they bound
        the step)."""
        self.prior_s = check_td(prior_s, "timing.td_s")
        self.sigma_s, self.estimate = sigma_s, estimate
        self.max_offset_s = max_offset_s
        self.td = self.prior_s  # frames are placed with this now, s
        self.frame_times = np.asarray(frame_times if frame_times is not None else [])
        self._placed: dict[int, float] = {}  # frame index -> td it was placed with
        self.last_index: int | None = None  # of the last frame placed
        self.recorded: list[float] = []  # per accepted keyframe, s

    def bounds(self) -> tuple[float, float]:
        """(center, span): td stays within center +- span, seconds (the frames are
        placed within it; the smoother's td state is held there too)."""
        return self.prior_s, self.max_offset_s

    def window_prior(self) -> tuple[float, float]:
        """(td, sigma) for a new window's td state: where the frames are placed now."""
        return self.td, self.sigma_s

    def max_step_s(self) -> float:
        """How far td may move now: just under half the interval from the last
        frame placed to the next one (after the last frame: to the one before; no
        limit without stamps)."""
        i, times = self.last_index, self.frame_times
        if i is None or len(times) < 2 or i >= len(times):
            return np.inf
        j = i + 1 if i + 1 < len(times) else i
        return STEP_FRACTION * float(times[j] - times[j - 1])

    def follow(self, estimate_s: float) -> None:
        """The smoother's estimate, for the frames to come: within `max_offset_s`
        of the prior, and at most `max_step_s` from the current td."""
        span = self.max_offset_s
        target = float(np.clip(estimate_s, self.prior_s - span, self.prior_s + span))
        step = self.max_step_s()
        self.td = float(np.clip(target, self.td - step, self.td + step))

    def place(self, index: int) -> float:
        """The td frame `index` is placed with (all frames pass here in order)."""
        self.last_index = index
        if self.estimate:
            self._placed[index] = self.td
        return self.td

    def placed_with(self, index: int) -> float:
        """The td frame `index` was placed with (older frames' are forgotten)."""
        td = self._placed.pop(index, self.td)
        for i in [i for i in self._placed if i < index]:
            del self._placed[i]
        return td

    def record(self) -> None:
        """An accepted keyframe: the td the frames after it are placed with."""
        self.recorded.append(self.td)

    def amend_record(self) -> None:
        """The last keyframe's record, after a `follow` that placed nothing yet."""
        self.recorded[-1] = self.td


class ShutterStamp(str, Enum):
    """Which instant of a rolling-shutter frame its stamp names."""

    FIRST_ROW = "first_row"
    """The start of exposure of the first row (Android's SENSOR_TIMESTAMP; Kalibr's
    rolling-shutter model, t + row * line_delay)."""
    MIDDLE_ROW = "middle_row"
    """The mid-exposure of the middle row (the default where a source states a
    readout but no stamp: what mobivio's simulator wrote before it had a choice)."""

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class RollingShutter:
    """A camera's rolling shutter: when each sensor row was exposed."""

    readout_s: float  # first row to last, seconds (0: a global shutter)
    stamp: ShutterStamp = ShutterStamp.MIDDLE_ROW
    exposure_s: float = 0.0
    """Exposure time, seconds: with a first-row stamp (the start of exposure) each
    row's mid-exposure is half of it later; 0 when unknown (then half the exposure
    ends up in td)."""

    def __post_init__(self) -> None:
        for name in ("readout_s", "exposure_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value < 1.0):
                raise InputError(
                    f"rolling shutter {name} must be in seconds (0 to 1), got {value!r}"
                )

    @property
    def is_global(self) -> bool:
        """Every row's mid-exposure is the stamp's instant."""
        first = self.stamp is ShutterStamp.FIRST_ROW
        return self.readout_s == 0 and (not first or self.exposure_s == 0)

    def row_offset_s(self, row: np.ndarray, height: int) -> np.ndarray:
        """Seconds from the stamp to the mid-exposure of sensor row(s) `row` (the
        distorted pixel's row, 0 at the top) of an image `height` rows high."""
        frac = np.asarray(row, float) / height
        if self.stamp is ShutterStamp.FIRST_ROW:
            return self.readout_s * frac + 0.5 * self.exposure_s
        return self.readout_s * (frac - 0.5)


def shutter_from_fields(
    readout: object, stamp: object, exposure: object, where: str
) -> RollingShutter | None:
    """A rolling shutter from a calibration file's fields (None: no readout
    stated); a bad value is a one-line error naming `where`."""
    if readout is None:
        if stamp is not None or exposure is not None:
            raise InputError(
                f"{where}: rolling_shutter_stamp/exposure_s without"
                " rolling_shutter_readout_s; state the readout time in seconds"
            )
        return None
    try:
        kind = ShutterStamp(stamp) if stamp is not None else ShutterStamp.MIDDLE_ROW
    except ValueError:
        raise InputError(
            f"{where}: rolling_shutter_stamp must be first_row or middle_row,"
            f" got {stamp!r}"
        ) from None
    values = []
    for name, value in (
        ("rolling_shutter_readout_s", readout),
        ("exposure_s", exposure),
    ):
        if value is None:
            values.append(0.0)
            continue
        number = _seconds(value)
        if number is None or not 0.0 <= number < 1.0:
            raise InputError(
                f"{where}: {name} must be a time in seconds (0 to 1), got {value!r}"
            )
        values.append(float(number))
    return RollingShutter(values[0], kind, values[1])


def _seconds(value: object) -> float | None:
    """A YAML scalar as a float (PyYAML reads `5e-05` as a string), or None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float, str)):
        try:
            return float(value)
        except ValueError:
            return None
    return None
