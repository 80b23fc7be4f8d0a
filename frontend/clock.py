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
"""

from __future__ import annotations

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
