"""White-noise densities read from a moving recording's spectrum (`noise.adapt`).

The reference is the noise the simulator drew (its device file), independent of
the estimator; the motion is the simulator's hand-held tablet motion. Measured
(seeds 0-2, 20 s and 60 s, 48.53 Hz): estimate / truth 0.96-1.075 per axis; the
motion alone (no noise) reads 0.4-17.5 % of the noise density.
"""

from dataclasses import replace

import numpy as np
import pytest

from backend.stages import run_noise, simulator_config
from backend.vio.config import PipelineConfig
from backend.vio.noise_model import NoiseConfig
from frontend.datasets.device import load_device
from frontend.imu_noise.in_motion import noise_in_motion
from frontend.sim.simulate import simulate
from tests.conftest import DEVICES


def _handheld(seed: int, scale: float = 1.0, use_noise: bool = True, dur: float = 20):
    noise = load_device(DEVICES / "asus_tf201.yaml")
    noise = replace(
        noise,
        accel_sigma=noise.accel_sigma * scale,
        gyro_sigma=noise.gyro_sigma * scale,
    )
    conf = simulator_config("tablet", overrides=[f"duration_s={dur}"], seed=seed)
    conf = replace(conf, imu=replace(conf.imu, use_noise=use_noise))
    sim = simulate(conf, noise)
    return sim.imu.samples, np.r_[noise.accel_density, noise.gyro_density]


@pytest.mark.parametrize("seed", [0, 1])
def test_the_white_floor_under_handheld_motion(seed):
    imu, truth = _handheld(seed)
    est = noise_in_motion(imu)
    ratio = est.density / truth
    assert np.all(np.abs(ratio - 1) < 0.2), ratio  # measured within 7.5 %
    # the trivial answer, the moving signal's own spread per sample, is far off
    raw = np.r_[imu.accel.std(0), imu.gyro.std(0)] / np.sqrt(imu.rate_hz)
    assert np.all(raw / truth > 3)


def test_follows_the_noise_and_not_the_motion():
    imu1, truth = _handheld(2)
    imu2, _ = _handheld(2, scale=2.0)
    clean, _ = _handheld(2, use_noise=False)
    ratio = noise_in_motion(imu2).density / noise_in_motion(imu1).density
    assert np.all(np.abs(ratio - 2) < 0.3), ratio  # twice the noise reads twice
    assert np.all(noise_in_motion(clean).density < 0.35 * truth)  # measured < 0.18


def test_too_short_a_recording_is_refused():
    imu, _ = _handheld(0, dur=1.0)
    with pytest.raises(ValueError, match="too few"):
        noise_in_motion(imu)


def test_a_run_reports_the_model_it_used(sim_stereo_seq):
    """metrics.json's `noise`: stated vs used, the source; a wrong sensor.yaml is
    replaced with noise.adapt, kept without it."""
    from backend.stages import as_sequence

    seq = as_sequence(sim_stereo_seq)
    wrong = replace(
        seq.noise,
        accel_sigma=seq.noise.accel_sigma * 10,
        gyro_sigma=seq.noise.gyro_sigma * 10,
    )
    seq = replace(seq, noise=wrong)
    truth = load_device(DEVICES / "asus_tf201.yaml")
    truth_d = np.r_[truth.accel_density, truth.gyro_density]
    plain = PipelineConfig()
    model, info = run_noise(plain, seq)
    assert model is wrong and not info.adapted and "sensor.yaml" in info.source
    adapt = replace(plain, noise=NoiseConfig(adapt=True))
    model, info = run_noise(adapt, seq)
    used = np.array(list(info.used.values()))
    assert info.adapted and "estimated from the recording" in info.source
    # 3 s at 48.53 Hz: a coarse spectrum, but an order of magnitude is not in doubt
    assert np.all(np.abs(np.log(used / truth_d)) < np.log(1.6)), used / truth_d
    np.testing.assert_allclose(np.r_[model.accel_density, model.gyro_density], used)
    # the walks follow the white noise, per sensor (here: 10x too large, as stated)
    ratio = used / np.r_[wrong.accel_density, wrong.gyro_density]
    np.testing.assert_allclose(
        model.accel_random_walk / wrong.accel_random_walk,
        np.exp(np.log(ratio[:3]).mean()),
    )
    assert 0.05 < model.gyro_random_walk[0] / wrong.gyro_random_walk[0] < 0.2
    kept = replace(plain, noise=NoiseConfig(adapt=True, adapt_walks=False))
    model, _ = run_noise(kept, seq)
    np.testing.assert_array_equal(model.gyro_random_walk, wrong.gyro_random_walk)
