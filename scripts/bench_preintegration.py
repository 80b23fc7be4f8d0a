"""Error of GTSAM IMU preintegration on noise-free simulated hand-held motion.

GTSAM integrates each measurement as constant over its interval (first order). At the
tablet's 48.53 Hz this costs real accuracy on hand-held motion; sub-stepping between
samples (linear interpolation) recovers most of it. Prints errors per 1 s window.

    .venv/bin/python scripts/bench_preintegration.py [--seeds 3] [--window-s 1.0]
"""

from __future__ import annotations

import argparse

import gtsam
import numpy as np

from backend.resources import device_path
from frontend.datasets.device import load_device
from frontend.geometry import log_so3
from frontend.sim import SimulatorConfig, simulate
from frontend.sim.simulate import ImuSimConfig


def preintegrate(
    t, gyro, accel, t0, t1, substeps: int
) -> gtsam.PreintegratedImuMeasurements:
    params = gtsam.PreintegrationParams.MakeSharedU(9.81)
    params.setAccelerometerCovariance(np.eye(3) * 1e-6)  # values irrelevant: no noise
    params.setGyroscopeCovariance(np.eye(3) * 1e-8)
    params.setIntegrationCovariance(np.eye(3) * 1e-10)
    pim = gtsam.PreintegratedImuMeasurements(params, gtsam.imuBias.ConstantBias())
    i0, i1 = np.searchsorted(t, t0), np.searchsorted(t, t1)
    for k in range(i0, i1):
        dt = t[k + 1] - t[k]
        for s in range(substeps):
            if substeps == 1:
                g, a = gyro[k], accel[k]
            else:  # midpoint of the sub-step, samples linearly interpolated
                w = (s + 0.5) / substeps
                g, a = (
                    (1 - w) * gyro[k] + w * gyro[k + 1],
                    (1 - w) * accel[k] + w * accel[k + 1],
                )
            pim.integrateMeasurement(a, g, dt / substeps)
    return pim


def window_errors(sim, window_s: float, substeps: int) -> np.ndarray:
    imu = sim.imu.samples
    t, out = imu.timestamps, []
    for t0 in np.arange(2.5, t[-1] - window_s - 0.5, window_s):
        k0 = np.searchsorted(t, t0)
        k1 = np.searchsorted(t, t0 + window_s)
        pim = preintegrate(t, imu.gyro, imu.accel, t[k0], t[k1], substeps)
        s = sim.motion.state(np.array([t[k0], t[k1]]))
        start = gtsam.NavState(gtsam.Pose3(s.world_from_body[0]), s.velocity[0])
        pred = pim.predict(start, gtsam.imuBias.ConstantBias())
        dp = np.linalg.norm(pred.pose().translation() - s.world_from_body[1, :3, 3])
        dr = np.linalg.norm(
            log_so3(pred.pose().rotation().matrix().T @ s.world_from_body[1, :3, :3])
        )
        out.append((dp, dr))
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--window-s", type=float, default=1.0)
    args = parser.parse_args()
    noise = load_device(device_path("asus_tf201"))
    print(f"window {args.window_s:g} s, hand-held tablet motion, noise-free IMU")
    print(
        f"{'rate Hz':>8} {'substeps':>8} {'pos mm (median / max)':>24}"
        f" {'rot mrad (median / max)':>26}"
    )
    for rate in (48.53, 100.0, 200.0):
        errs = {n: [] for n in (1, 4, 16)}
        for seed in range(args.seeds):
            conf = SimulatorConfig(
                duration_s=20.0,
                seed=seed,
                imu=ImuSimConfig(use_noise=False, rate_hz=rate),
            )
            sim = simulate(conf, noise)
            for n in errs:
                errs[n].append(window_errors(sim, args.window_s, n))
        for n, e in errs.items():
            e = np.vstack(e) * 1e3
            print(
                f"{rate:8.2f} {n:8d} {np.median(e[:, 0]):11.3f} / {e[:, 0].max():8.3f}"
                f" {np.median(e[:, 1]):12.3f} / {e[:, 1].max():8.3f}"
            )


if __name__ == "__main__":
    main()
