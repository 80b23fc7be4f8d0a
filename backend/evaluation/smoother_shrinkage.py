"""The smoother's shrinkage of IMU window residuals along its own trajectory.

A smoother that fused an IMU pulls its states toward the IMU's prediction: the
residual r of a window [keyframe i, keyframe j] between its estimates has covariance

    Cov(r) = S - H P H^T

(S the noise's, as `noise_estimation` models it; P the smoother's joint marginal
covariance of X(i), V(i), X(j); H the Jacobian of r with respect to them), not S.
Estimating the noise along a smoothed trajectory without the second term returns
0.2-1.0x the truth (scripts/bench_noise_smoother_shrink.py); with it, the truth
(tests/test_noise_from_motion.py). The term is exact when the smoother ran with
the model being estimated, so it serves a run -> estimate -> run iteration at its
fixed point. It needs P, which a run folder does not hold (only per-keyframe
marginals): this works on a GTSAM graph and its solution.
"""

from __future__ import annotations

import gtsam
import numpy as np
from gtsam.symbol_shorthand import V, X

from frontend.types import Sequence

from ..vio.preintegration import preintegrate
from .consistency import _error


def shrinkage(
    marginals: gtsam.Marginals,
    values: gtsam.Values,
    keyframe_times: np.ndarray,
    seq: Sequence,
    params: gtsam.PreintegrationCombinedParams,
    starts: np.ndarray,
    lengths: np.ndarray,
    substeps: int = 4,
) -> np.ndarray:
    """(W, 6, 6) H P H^T of the windows (starts, lengths) whose ends are keyframes
    (`keyframe_times`, keys X(k), V(k)); biases zero-order as the trajectory's (the
    smoother's bias is taken as known). Subtract it from the windows' fixed term
    (`EstimationWindows.cov_gt`)."""
    out = np.empty((len(starts), 6, 6))
    bias = gtsam.imuBias.ConstantBias()
    for n, (t0, L) in enumerate(
        zip(np.asarray(starts), np.asarray(lengths), strict=True)
    ):
        i = int(np.argmin(np.abs(keyframe_times - t0)))
        j = int(np.argmin(np.abs(keyframe_times - (t0 + L))))
        keys = gtsam.KeyVector([X(i), V(i), X(j)])
        P = marginals.jointMarginalCovariance(keys).fullMatrix()  # 6 + 3 + 6
        pim = preintegrate(
            params, seq.imu, keyframe_times[i], keyframe_times[j], bias, substeps,
            combined=False,
        )  # fmt: skip
        Ti, vi, Tj = values.atPose3(X(i)), values.atVector(V(i)), values.atPose3(X(j))

        def residual(d: np.ndarray) -> np.ndarray:
            A, C = Ti.retract(d[0:6]), Tj.retract(d[9:15])  # noqa: B023
            state = gtsam.NavState(A, vi + d[6:9])  # noqa: B023
            return _error(pim.predict(state, bias), A.matrix(), C.matrix())  # noqa: B023

        r0, h = residual(np.zeros(15)), 1e-6
        H = np.column_stack(
            [(residual(h * e) - r0) / h for e in np.eye(15)]
        )  # numerical: r is smooth, 1e-6 in the tangent is far inside its range
        out[n] = H @ P @ H.T
    return out
