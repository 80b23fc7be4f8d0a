"""How much a smoother's fusion shrinks the noise estimated along its trajectory.

A simulated 60 s IMU (tests/test_noise_from_motion.py's constant-twist scenario and
anisotropic white noise, 200 Hz) is fused with noisy pose priors every 0.1 s (a
stand-in for vision: sigma position / rotation per keyframe) by a GTSAM batch
smoother (ImuFactor between keyframes, the true noise, zero bias). The noise is then
estimated (`estimate_noise_from_motion`, white windows 0.2 and 0.5 s) along the
ground truth and along the smoothed keyframes; prints estimate / truth per axis
(accel x y z, gyro x y z). Not a timing.

    python scripts/bench_noise_smoother_shrink.py
"""

import sys
from pathlib import Path

import gtsam
import numpy as np
from gtsam.symbol_shorthand import B, V, X

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_noise_from_motion import (  # noqa: E402
    NO_GT_ERROR,
    WHITE,
    MotionNoiseConfig,
    _truth_white,
    simulated,
)

from backend.evaluation.noise_from_motion import (  # noqa: E402
    estimate_noise_from_motion,
)
from backend.vio.noise_model import NoiseConfig, preintegration_params  # noqa: E402
from backend.vio.preintegration import preintegrate  # noqa: E402
from frontend.geometry import exp_so3  # noqa: E402
from frontend.types import Trajectory  # noqa: E402


def smoothed(seq, noise, dt_kf, sig_p, sig_r, rng):  # type: ignore[no-untyped-def]
    """Keyframes every dt_kf s of a batch smoother: IMU factors between them (the
    true noise, zero bias) and pose priors at truth + noise (sig_p m, sig_r rad)."""
    gt = seq.ground_truth
    params = preintegration_params(NoiseConfig(integration_sigma=0.0), noise)
    t = gt.timestamps
    kf = np.arange(0, len(t), int(round(dt_kf * 200)))
    g = gtsam.NonlinearFactorGraph()
    init = gtsam.Values()
    bias = gtsam.imuBias.ConstantBias()
    g.add(
        gtsam.PriorFactorConstantBias(
            B(0), bias, gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
        )
    )
    init.insert(B(0), bias)
    pn = gtsam.noiseModel.Diagonal.Sigmas(np.r_[[sig_r] * 3, [sig_p] * 3])
    for k, i in enumerate(kf):
        T = gt.world_from_body[i]
        Tn = T.copy()
        Tn[:3, :3] = T[:3, :3] @ exp_so3(rng.normal(size=3) * sig_r)
        Tn[:3, 3] += T[:3, :3] @ (rng.normal(size=3) * sig_p)
        g.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(Tn), pn))
        init.insert(X(k), gtsam.Pose3(T))
        init.insert(V(k), gt.velocity[i])
        if k:
            pim = preintegrate(
                params, seq.imu, t[kf[k - 1]], t[i], bias, 1, combined=False
            )
            g.add(gtsam.ImuFactor(X(k - 1), V(k - 1), X(k), V(k), B(0), pim))
    res = gtsam.LevenbergMarquardtOptimizer(g, init).optimize()
    P = np.array([res.atPose3(X(k)).matrix() for k in range(len(kf))])
    Vv = np.array([res.atVector(V(k)) for k in range(len(kf))])
    z = np.zeros((len(kf), 3))
    return Trajectory(t[kf], P, Vv, z, z)


def main() -> None:
    seq = simulated(WHITE, 61.0, seed=1)
    conf = MotionNoiseConfig(
        white_windows_s=(0.2, 0.5),
        walk_windows_s=(),
        check_windows_s=(0.5,),
        block_s=5.0,
        consistency=NO_GT_ERROR,
    )
    truth = _truth_white(WHITE)
    ref = estimate_noise_from_motion(seq, WHITE, conf)
    print(
        "along GT   / truth",
        np.round(ref.white.density / truth, 2),
        "relerr",
        np.round(ref.white.relative_error(), 2),
    )
    rng = np.random.default_rng(0)
    for sp, sr in ((1e-2, 5e-3), (3e-3, 1e-3), (1e-3, 3e-4)):
        tr = smoothed(seq, WHITE, 0.1, sp, sr, rng)
        r = estimate_noise_from_motion(seq, WHITE, conf, trajectory=tr)
        print(
            f"smoothed, vision {sp * 1e3:g} mm / {sr * 1e3:g} mrad: / truth",
            np.round(r.white.density / truth, 2),
            "relerr",
            np.round(r.white.relative_error(), 2),
            [(c.length_s, np.round(c.mean_nees, 2)) for c in r.checks],
        )


if __name__ == "__main__":
    main()
