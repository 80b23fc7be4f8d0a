"""How much a smoother's fusion shrinks the noise estimated along its trajectory,
and the correction that restores it.

A simulated 60 s IMU (tests/test_noise_from_motion.py's constant-twist scenario and
anisotropic white noise, 200 Hz) is fused with noisy pose priors every 0.1 s (a
stand-in for vision: sigma position / rotation per keyframe) by a GTSAM batch
smoother (`fused`: ImuFactor between keyframes, the true noise, zero bias). The
white noise is then estimated on 0.2 and 0.5 s windows along the ground truth,
along the smoothed keyframes, and along them with the smoother's joint covariance
subtracted (`backend.evaluation.smoother_shrinkage`); prints estimate / truth per
axis (accel x y z, gyro x y z). Not a timing.

    python scripts/bench_noise_smoother_shrink.py
"""

import argparse
import dataclasses
import sys
from pathlib import Path

import gtsam
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_noise_from_motion import (  # noqa: E402
    SMOOTHED,
    WHITE,
    WRONG_BASE,
    _truth_white,
    fused,
    simulated,
)

from backend.evaluation.consistency import flight_interval  # noqa: E402
from backend.evaluation.noise_estimation import (  # noqa: E402
    estimation_windows,
    fit_variances,
    model_variances,
    tiled_windows,
)
from backend.evaluation.noise_from_motion import blocks_of  # noqa: E402
from backend.evaluation.smoother_shrinkage import shrinkage  # noqa: E402
from backend.vio.noise_model import NoiseConfig, preintegration_params  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seed", type=int, default=1, help="seed of the simulated IMU")
    args = p.parse_args()
    seq = simulated(WHITE, 61.0, seed=args.seed)
    truth = _truth_white(WHITE)
    params = preintegration_params(NoiseConfig(), WHITE)
    theta0 = np.r_[model_variances(WRONG_BASE), np.full(3, 1e-14)]
    free = np.arange(6)

    def windows(traj):  # type: ignore[no-untyped-def]
        blocks, _ = blocks_of(flight_interval(traj, SMOOTHED.consistency), SMOOTHED)
        s, L, c = tiled_windows(blocks, (0.2, 0.5), traj.timestamps)
        along = dataclasses.replace(seq, ground_truth=traj)
        return s, L, estimation_windows(along, SMOOTHED, params, s, L, c)

    _, _, w = windows(seq.ground_truth)
    ratio = fit_variances(w, free, theta0).density / truth
    print("along the ground truth            ", np.round(ratio, 2))
    for sp, sr in ((1e-2, 5e-3), (3e-3, 1e-3), (1e-3, 3e-4)):
        traj, graph, values = fused(seq, WHITE, sp, sr, seed=0)
        s, L, w = windows(traj)
        plain = fit_variances(w, free, theta0).density / truth
        removed = shrinkage(
            gtsam.Marginals(graph, values), values, traj.timestamps, seq, params, s, L
        )
        w2 = dataclasses.replace(w, cov_gt=w.cov_gt - removed)
        corrected = fit_variances(w2, free, theta0).density / truth
        print(
            f"smoothed, {sp * 1e3:g} mm / {sr * 1e3:g} mrad: plain", np.round(plain, 2)
        )
        print("                       corrected", np.round(corrected, 2))


if __name__ == "__main__":
    main()
