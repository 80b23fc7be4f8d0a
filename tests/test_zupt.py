"""Vibration is not motion (issue 41, item 3): the zero-velocity test's gyro
criterion on the recorded EuRoC IMU, at rest with the rotors on and in flight."""

import numpy as np
import pytest

from backend.vio.initialization import InitConfig, is_static
from backend.vio.zupt import ZuptConfig, gyro_at_rest
from frontend.datasets import load_sequence
from frontend.types import ImuSamples

from .conftest import shared


@pytest.fixture(scope="module")
def v1_01():
    return load_sequence(shared("euroc/V1_01_micro"))


def test_rotor_vibration_at_rest_is_rest(v1_01):
    """V1_01 before take-off (0.5-4.5 s, 1 s windows): sample std 0.012-0.078 rad/s
    (above 0.01: the old sample-only test said 'moving' in all 7), block means at
    most 0.0063 rad/s (measured)."""
    imu, t0 = v1_01.imu, v1_01.imu.timestamps[0]
    conf = ZuptConfig()
    starts = np.arange(0.5, 4.0, 0.5)
    raw = [imu.slice(t0 + a, t0 + a + 1).gyro.std(0).max() for a in starts]
    assert min(raw) > conf.max_gyro_std  # the vibration is really there
    assert all(gyro_at_rest(conf, imu, t0 + a, t0 + a + 1) for a in starts)
    # the same verdict as the static start's (initialization.is_static)
    assert all(is_static(InitConfig(), imu, t0 + a, t0 + a + 1) for a in starts)


def test_flight_and_hover_are_not_rest(v1_01):
    """Every 1 s window of V1_01's flight (5.5-140 s, 269 windows, slow passages and
    hover included): block-mean std at least 0.021 rad/s (measured), not rest."""
    imu, t0 = v1_01.imu, v1_01.imu.timestamps[0]
    conf = ZuptConfig()
    flying = [
        gyro_at_rest(conf, imu, t0 + a, t0 + a + 1) for a in np.arange(5.5, 140, 0.5)
    ]
    assert len(flying) == 269 and not any(flying)


def test_slow_rotation_under_vibration_is_not_rest():
    """Simulated: vibration (0.05 rad/s at 18 Hz, EuRoC's level) at rest is rest; the
    same plus a slow 0.05 rad/s sway at 1 Hz (hover attitude corrections) is not."""
    rate = 200.0
    t = np.arange(0, 1.0, 1 / rate)
    vib = 0.05 * np.sqrt(2) * np.sin(2 * np.pi * 18 * t)[:, None] * np.ones(3)
    sway = 0.05 * np.sqrt(2) * np.sin(2 * np.pi * 1.0 * t)[:, None] * np.ones(3)
    accel = np.tile([0.0, 0.0, 9.81], (len(t), 1))
    conf = ZuptConfig()
    assert gyro_at_rest(conf, ImuSamples(t, vib, accel), 0.0, 1.0)
    assert not gyro_at_rest(conf, ImuSamples(t, vib + sway, accel), 0.0, 1.0)


def test_keyframes_faster_than_the_blocks(v1_01):
    """Keyframes at rest come 0.2-0.3 s apart, fewer than 4 blocks of 0.1 s: the block
    test looks back 0.4 s from the later one. V1_01 at rest (0.5-4.5 s) in 0.25 s
    intervals from 1 s (the rotors settle by then): rest in all 14; in flight
    (5.5-140 s, 537 intervals, hover and slow passages included) in none (measured
    both ways; before the look-back no short interval at rest passed, and a vibrating
    mono start lost track: 2 segments, tests/test_vibrating_rest.py)."""
    imu, t0 = v1_01.imu, v1_01.imu.timestamps[0]
    conf = ZuptConfig()
    rest = [
        gyro_at_rest(conf, imu, t0 + a, t0 + a + 0.25)
        for a in np.arange(1.0, 4.3, 0.25)
    ]
    assert len(rest) == 14 and all(rest)
    flying = [
        gyro_at_rest(conf, imu, t0 + a, t0 + a + 0.25)
        for a in np.arange(5.5, 139.75, 0.25)
    ]
    assert len(flying) == 537 and not any(flying)


def test_a_steady_turn_and_a_frozen_imu_are_not_rest(v1_01):
    """A tripod turning steadily at 0.37 rad/s has block means that agree as well as
    a rest's: the old `is_static` said rest, set the turn rate as the gyro bias, and
    the health check ended the segment at its first keyframe again and again
    (RecursionError on `tripod_turn --seed 3`). A stalled driver repeating one sample
    moves no channel at all. Neither is rest; the real rest before take-off still
    is (with its 77 mrad/s z bias under the 0.15 rad/s bound)."""
    rate = 200.0
    t = np.arange(0, 1.0, 1 / rate)
    rng = np.random.default_rng(0)
    accel = np.tile([0.0, 0.0, 9.81], (len(t), 1)) + 0.02 * rng.normal(size=(len(t), 3))
    turn = np.tile([0.0, 0.0, 0.37], (len(t), 1)) + 1e-3 * rng.normal(size=(len(t), 3))
    init, zupt = InitConfig(), ZuptConfig()
    assert not is_static(init, ImuSamples(t, turn, accel), 0.0, 1.0)
    quiet = turn - [0.0, 0.0, 0.37]
    assert is_static(init, ImuSamples(t, quiet, accel), 0.0, 1.0)  # the control
    stuck = ImuSamples(
        t, np.tile(quiet[0], (len(t), 1)), np.tile(accel[0], (len(t), 1))
    )
    assert not is_static(init, stuck, 0.0, 1.0)
    assert not gyro_at_rest(zupt, stuck, 0.0, 1.0)
    imu, t0 = v1_01.imu, v1_01.imu.timestamps[0]
    assert is_static(init, imu, t0 + 1.0, t0 + 2.0)
