import csv
import gzip

import numpy as np
import pytest

from frontend.imu_noise.allan import fit_allan, overlapping_adev

from .conftest import shared


def naive_oadev(y, tau0, m):
    """Direct definition: differences of overlapping cluster averages."""
    avg = np.array([y[k : k + m].mean() for k in range(len(y) - m + 1)])
    d = avg[m:] - avg[:-m]
    return np.sqrt(0.5 * np.mean(d**2))


def test_matches_direct_definition(rng):
    y = rng.normal(size=500) + np.cumsum(rng.normal(size=500)) * 0.01
    res = overlapping_adev(y, 0.01, np.array([1, 2, 5, 17, 60]))
    for m, dev in zip([1, 2, 5, 17, 60], res.adev[:, 0], strict=True):
        assert dev == pytest.approx(naive_oadev(y, 0.01, m), rel=1e-9)


def test_white_noise_slope_and_fit(rng):
    sigma, rate = 0.02, 100.0
    y = rng.normal(0, sigma, 200_000)
    res = overlapping_adev(y, 1 / rate)
    expected = sigma / np.sqrt(res.tau_s * rate)
    np.testing.assert_allclose(res.adev[:10, 0], expected[:10], rtol=0.03)
    assert np.all(res.lower[:, 0] < res.adev[:, 0]) and np.all(
        res.upper[:, 0] > res.adev[:, 0]
    )
    fit = fit_allan(res.tau_s, res.adev[:, 0], res.edf)
    assert fit.white_density == pytest.approx(sigma / np.sqrt(rate), rel=0.03)


def test_random_walk_is_resolved(rng):
    rate, n_density, k = 100.0, 1e-3, 1e-4
    n = 500_000
    y = rng.normal(0, n_density * np.sqrt(rate), n) + np.cumsum(
        rng.normal(0, k / np.sqrt(rate), n)
    )
    res = overlapping_adev(y, 1 / rate)
    fit = fit_allan(res.tau_s, res.adev[:, 0], res.edf)
    assert fit.white_density == pytest.approx(n_density, rel=0.05)
    assert fit.random_walk == pytest.approx(k, rel=0.3)


def test_reproduces_published_adis16405_allan_deviation():
    ref_path = shared(
        "imu_static/adis16405/published_allan_reference_avar_pkg_adis_av.csv"
    )
    log_path = shared("imu_static/adis16405/adis16405_imu1_100Hz.csv.gz")
    with open(ref_path) as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))][
            1:
        ]
    with gzip.open(log_path, "rt") as f:
        raw = np.loadtxt(
            f, delimiter=",", skiprows=1
        )  # raw units: deg/s and g, as published
    columns = {
        "Gyro_X": 1,
        "Gyro_Y": 2,
        "Gyro_Z": 3,
        "Accel_X": 4,
        "Accel_Y": 5,
        "Accel_Z": 6,
    }
    taus = sorted({float(r[1]) for r in rows})
    m = np.round(np.array(taus) * 100).astype(int)
    res = overlapping_adev(raw[:, 1:], 0.01, m)
    checked = 0
    for axis, tau, _avar, adev, *_ in rows:
        i, c = taus.index(float(tau)), columns[axis] - 1
        # measured: within 0.16 % everywhere (docs/results.md); bound ~3x
        assert res.adev[i, c] == pytest.approx(float(adev), rel=0.005), (axis, tau)
        checked += 1
    assert checked == 6 * 18
