import json

import numpy as np
import pytest

from frontend.datasets import euroc
from frontend.datasets.imu_log import LogConfig, read_imu_log
from frontend.errors import InputError
from frontend.imu_noise.characterize import (
    CharacterizeConfig,
    characterize,
    white_noise_views,
)
from frontend.imu_noise.stats import quantization_step
from frontend.sim import SimulatorConfig, simulate
from frontend.sim.handheld import HandheldConfig
from frontend.sim.simulate import CameraSimConfig, MotionConfig

from .conftest import run_cli, shared

STILL = HandheldConfig(
    amplitude_m=(0, 0, 0),
    target_amplitude_m=(0, 0, 0),
    tremor_amplitude_m=0.0,
    roll_amplitude_deg=0.0,
)


@pytest.fixture(scope="module")
def static_log(tmp_path_factory, tablet_noise):
    """A simulated 20-minute static log of the reference tablet (Table 1 + drift)."""
    conf = SimulatorConfig(
        duration_s=1200.0,
        seed=5,
        motion=MotionConfig(handheld=STILL),
        camera=CameraSimConfig(render=False),
    )
    sim = simulate(conf, tablet_noise)
    path = tmp_path_factory.mktemp("static") / "data.csv"
    euroc.write_imu(path, sim.imu.samples, sim.imu_ns)
    return path, sim


def test_recovers_table1_from_simulated_static_log(static_log, tablet_noise):
    path, sim = static_log
    result = characterize(CharacterizeConfig(), read_imu_log(path))
    assert result.rate_hz == pytest.approx(48.53, rel=5e-4)
    sigma = result.white_sigma()
    np.testing.assert_allclose(sigma[3:], tablet_noise.accel_sigma, rtol=0.03)
    np.testing.assert_allclose(sigma[:3], tablet_noise.gyro_sigma, rtol=0.03)
    truth = np.concatenate([tablet_noise.gyro_density, tablet_noise.accel_density])
    for view in white_noise_views(result).T:  # sigma/sqrt(f), Welch, Allan
        np.testing.assert_allclose(view, truth, rtol=0.05)
    # the study's plain std is inflated by the drifting bias; ours is not
    raw = np.array([result.axes[a].raw_std for a in ("accel_x", "accel_y", "accel_z")])
    assert np.all(raw > sigma[3:])
    model = result.noise_model("sim")
    np.testing.assert_allclose(
        model.accel_random_walk, tablet_noise.accel_random_walk, rtol=0.35
    )
    assert model.suggested_lag_s is not None and 0.5 < model.suggested_lag_s < 60
    assert result.gravity_axis is not None and not result.gravity_removed
    assert not result.warnings


def test_gravity_removed_stream_is_recognised(static_log):
    path, sim = static_log
    log = read_imu_log(path)
    from dataclasses import replace

    from frontend.types import ImuSamples

    s = log.samples
    linear = ImuSamples(s.timestamps, s.gyro, s.accel - s.accel.mean(0), True)
    result = characterize(CharacterizeConfig(), replace(log, samples=linear))
    assert result.gravity_removed


def test_a_log_in_the_wrong_unit_or_not_at_rest_is_flagged(static_log, rng):
    """The static log (no warnings above) read as if in g (|a| ~ 96 m/s^2), and with
    the device shaken (1 m/s^2, 0.2 rad/s of motion on every sample): each gets its
    own warning; a device file from them would be silently wrong."""
    from dataclasses import replace

    from frontend.types import ImuSamples

    log = read_imu_log(static_log[0])
    s = log.samples

    def warnings_of(gyro, accel):
        changed = replace(log, samples=ImuSamples(s.timestamps, gyro, accel))
        return characterize(CharacterizeConfig(), changed).warnings

    in_g = warnings_of(s.gyro, 9.80665 * s.accel)
    assert any("check the accelerometer unit" in w for w in in_g), in_g
    shaken = warnings_of(
        s.gyro + 0.2 * rng.standard_normal(s.gyro.shape),
        s.accel + rng.standard_normal(s.accel.shape),
    )
    assert any("likely moved" in w for w in shaken), shaken
    assert not any("unit" in w for w in shaken)


def test_cli_writes_all_outputs_without_nan(static_log, tmp_path):
    path, _ = static_log
    out = tmp_path / "noise"
    result = run_cli("imu", "characterize", str(path), "--out", str(out))
    assert result.returncode == 0, result.stderr
    for name in (
        "device.yaml",
        "imu.yaml",
        "report.md",
        "characterization.json",
        "figures.json",
    ):
        assert (out / name).is_file()
    for fig in ("bias_blocks", "histograms", "psd", "allan", "qq"):
        assert (out / "figures" / f"{fig}.png").stat().st_size > 10_000

    def no_nan(token):
        raise AssertionError(f"non-finite number {token} in JSON")

    numbers = json.loads(
        (out / "characterization.json").read_text(), parse_constant=no_nan
    )
    assert numbers["timing"]["rate_hz"] == pytest.approx(48.53, rel=5e-4)
    report = (out / "report.md").read_text()
    assert "Table 1" in report and "nan" not in report.lower()
    from frontend.datasets.device import load_device

    device = load_device(out / "device.yaml")
    assert device.rate_hz == pytest.approx(48.53, rel=5e-4)
    assert device.accel_covariance is not None


def test_mpu6050_quantization_is_detected():
    log = read_imu_log(shared("imu_static/mpu6050/static_100s_100Hz.csv"))
    assert log.samples.rate_hz == pytest.approx(100.0)
    result = characterize(CharacterizeConfig(), log)
    lsb_gyro = np.pi / 180 / 131
    assert result.axes["gyro_x"].quantization_step == pytest.approx(lsb_gyro, rel=1e-6)
    step = result.axes["accel_z"].quantization_step
    lsb_accel = 9.80665 / 16384
    assert step is not None and step / lsb_accel == pytest.approx(
        round(step / lsb_accel), abs=1e-6
    )


def test_quantization_step_on_synthetic_data(rng):
    assert quantization_step(rng.normal(size=5000)) is None
    q = 0.0137
    assert quantization_step(
        np.round(rng.normal(0, 0.05, 5000) / q) * q
    ) == pytest.approx(q)


def write_csv(path, t, values, header="t,gx,gy,gz,ax,ay,az"):
    rows = np.column_stack([t, values])
    path.write_text(
        header + "\n" + "\n".join(",".join(f"{x:.9g}" for x in r) for r in rows) + "\n"
    )


def test_plain_csv_units_and_gaps(tmp_path, rng):
    n = 20_000
    t = np.arange(n) / 100.0
    t[10_000:] += 2.0  # a 2 s gap
    values = np.column_stack(
        [rng.normal(0, 0.1, (n, 3)), rng.normal(0, 0.002, (n, 3)) + [0, 0, 1]]
    )
    path = tmp_path / "log.csv"
    write_csv(
        path,
        t,
        values,
        "time,gyro_x_deg_s,gyro_y_deg_s,gyro_z_deg_s,acc_x_g,acc_y_g,acc_z_g",
    )
    log = read_imu_log(path)
    assert "deg/s" in log.units and log.samples.accel[:, 2].mean() == pytest.approx(
        9.80665, rel=1e-3
    )
    result = characterize(CharacterizeConfig(), log)
    assert (
        len(result.timing.gaps) == 1 and result.segment[1] - result.segment[0] == 10_000
    )
    assert any("gap" in x for x in result.limitations)
    assert result.axes["gyro_x"].white_std == pytest.approx(0.1 * np.pi / 180, rel=0.05)


def test_short_log_states_limitation(tmp_path, rng):
    path = tmp_path / "short.csv"
    write_csv(path, np.arange(2000) / 100.0, rng.normal(size=(2000, 6)) * 0.01)
    result = characterize(CharacterizeConfig(), read_imu_log(path))
    assert result.allan is None and any("Allan" in x for x in result.limitations)
    assert np.all(np.isfinite(result.white_sigma()))


def test_duplicates_dropped_backwards_rejected(tmp_path, rng):
    path = tmp_path / "dup.csv"
    t = np.arange(1000) / 100.0
    t[500] = t[499]
    write_csv(path, t, rng.normal(size=(1000, 6)))
    log = read_imu_log(path)
    assert log.num_duplicates_dropped == 1 and len(log.samples) == 999
    t[500] = t[498]
    write_csv(path, t, rng.normal(size=(1000, 6)))
    with pytest.raises(InputError, match=r"line 502: timestamp goes backwards"):
        read_imu_log(path)


@pytest.mark.parametrize(
    "content, message",
    [
        ("t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n0.01,1,2,nan,4,5,6\n", "line 3: NaN"),
        ("t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5\n", "line 2 has 6 columns"),
        ("t,gx,gy,gz,ax,ay,az\n", "no data rows"),
    ],
)
def test_bad_logs_one_line_exit_2(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    result = run_cli("imu", "characterize", str(path), "--out", str(tmp_path / "o"))
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "bad.csv" in result.stderr
    assert "Traceback" not in result.stderr and not (tmp_path / "o").exists()


def test_rate_option_replaces_timestamps(tmp_path, rng):
    path = tmp_path / "x.csv"
    write_csv(path, np.zeros(1), rng.normal(size=(1, 6)))
    write_csv(
        path, np.arange(3000) * 0.0, rng.normal(size=(3000, 6))
    )  # no usable times
    log = read_imu_log(path, LogConfig(rate_hz=50.0))
    assert log.samples.rate_hz == pytest.approx(50.0) and log.timestamps_synthesized
