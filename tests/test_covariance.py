"""Keyframe pose covariances: the marginal of a toy graph against GTSAM's own
`Marginals` and the prior it holds, and on a short simulated run against iSAM2's
own marginal, in the run folder (`keyframe_covariance.csv`, metrics)."""

from __future__ import annotations

import json

import gtsam
import numpy as np
import pytest
from gtsam.symbol_shorthand import X

from backend.config import load_pipeline_config
from backend.evaluation.exports import read_covariance, read_states
from backend.evaluation.run_io import write_run
from backend.vio.covariance import pose_covariance, world_blocks
from backend.vio.pipeline import run
from backend.vio.smoother import VioSmoother
from frontend.datasets import load_sequence
from frontend.datasets.device import load_device
from frontend.geometry import make_pose


def _rz(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_prior_marginal_world_frame_and_dead_reckoning():
    """A pose with only a prior has the prior's covariance; its position block in
    the world frame is turned by the pose's rotation (GTSAM's tangent is rotation
    then position, in the body frame: swapping either would fail); a pose reached
    by an odometry step is less certain, and equals GTSAM's `Marginals`."""
    T0 = make_pose(_rz(90.0), np.array([1.0, 2.0, 0.5]))
    prior = np.diag([1e-4, 2e-4, 3e-4, 0.1**2, 0.01**2, 0.02**2])
    graph = gtsam.NonlinearFactorGraph()
    graph.add(
        gtsam.PriorFactorPose3(
            X(0), gtsam.Pose3(T0), gtsam.noiseModel.Gaussian.Covariance(prior)
        )
    )
    step = gtsam.Pose3(gtsam.Rot3.Yaw(0.3), np.array([0.5, 0.0, 0.0]))
    odometry = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.01] * 3 + [0.05] * 3))
    graph.add(gtsam.BetweenFactorPose3(X(0), X(1), step, odometry))
    values = gtsam.Values()
    values.insert(X(0), gtsam.Pose3(T0))
    values.insert(X(1), gtsam.Pose3(T0).compose(step))

    cov0 = pose_covariance(graph, values, X(0))
    np.testing.assert_allclose(cov0, prior, rtol=1e-9, atol=1e-15)
    position, rotation = world_blocks(T0[None], cov0[None])
    # body x (sigma 0.1 m) is world y after the 90 degree yaw
    np.testing.assert_allclose(
        np.diag(position[0]), [0.01**2, 0.1**2, 0.02**2], rtol=1e-9
    )
    np.testing.assert_allclose(rotation[0], prior[:3, :3])

    cov1 = pose_covariance(graph, values, X(1))
    reference = gtsam.Marginals(graph, values).marginalCovariance(X(1))
    np.testing.assert_allclose(cov1, reference, rtol=1e-9, atol=1e-15)
    assert np.trace(cov1[3:, 3:]) > np.trace(cov0[3:, 3:]) + 0.05**2 * 2


def test_indeterminate_gives_nan():
    """A pose no factor constrains: NaN, not an exception (the run goes on)."""
    graph = gtsam.NonlinearFactorGraph()
    graph.add(
        gtsam.PriorFactorPose3(
            X(0), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(6, 0.1)
        )
    )
    graph.add(  # X(1)'s rotation about z is free
        gtsam.PoseTranslationPrior3D(
            X(1), gtsam.Pose3(), gtsam.noiseModel.Isotropic.Sigma(3, 0.1)
        )
    )
    values = gtsam.Values()
    values.insert(X(0), gtsam.Pose3())
    values.insert(X(1), gtsam.Pose3())
    assert np.isnan(pose_covariance(graph, values, X(1))).all()


def test_run_writes_the_smoothers_marginals(tiny_seq, tmp_path, monkeypatch):
    """Every covariance the run reads equals iSAM2's own `marginalCovariance` of the
    same key (a different elimination); the run folder holds one finite, positive
    definite row per states.csv row, and metrics.json the median position sigma
    (against the marginals, two-sided near the measured 5.58 mm)."""
    checked = []
    read = VioSmoother.covariance

    def compared(self: VioSmoother, k: int) -> np.ndarray:
        cov = read(self, k)
        if self.smoother.getLinearizationPoint().exists(X(k)):
            own = self.smoother.marginalCovariance(X(k))
            np.testing.assert_allclose(cov, own, atol=1e-7 * np.abs(own).max())
            checked.append(k)
        return cov

    monkeypatch.setattr(VioSmoother, "covariance", compared)
    seq = load_sequence(tiny_seq)
    conf = load_pipeline_config([], ["smoother.covariance=true"])
    result = run(conf, seq, load_device(tiny_seq / "device.yaml"))
    cov = result.keyframe_covariance
    assert cov is not None and cov.shape == (len(result.keyframes), 6, 6)
    assert len(checked) >= len(cov)
    np.testing.assert_allclose(cov, np.swapaxes(cov, 1, 2), rtol=1e-6, atol=1e-15)
    assert (np.linalg.eigvalsh(cov) > 0).all()

    out = tmp_path / "run"
    write_run(out, conf, seq, result)
    loaded = read_covariance(out)
    assert loaded is not None
    t, position = loaded
    np.testing.assert_array_equal(t, read_states(out / "states.csv").timestamps)
    assert (np.linalg.eigvalsh(position) > 0).all()
    np.testing.assert_allclose(  # the trace does not depend on the frame
        np.trace(position, axis1=1, axis2=2),
        np.trace(cov[:, 3:, 3:], axis1=1, axis2=2),
        rtol=1e-5,
    )
    metrics = json.loads((out / "metrics.json").read_text())
    stats = metrics["pose_covariance"]
    assert stats["num_indeterminate"] == 0
    # the median over keyframes of sqrt(trace) of the position block, recomputed
    # from iSAM2's own marginals (checked above): measured 5.58 mm over 7 keyframes
    sigma = np.sqrt(np.trace(cov[:, 3:, 3:], axis1=1, axis2=2))
    assert stats["position_sigma_m_p50"] == pytest.approx(np.median(sigma), rel=1e-6)
    # the first keyframe holds the start's 1 mm per-axis position prior: sqrt(3) mm
    # (measured 1.7321 mm); later ones are less certain (the position is not seen)
    assert sigma[0] == pytest.approx(np.sqrt(3) * 1e-3, rel=1e-3)
    assert (sigma[1:] > sigma[0]).all()
    # both ways near the measured 5.58 mm: a per-axis sigma (3.2 mm) or a variance
    # (3e-5) instead of sqrt(trace) fails, so does a covariance 2x off in sigma
    assert 4.5e-3 < stats["position_sigma_m_p50"] < 7.0e-3
    assert metrics["timing"]["covariance_ms_p50"] > 0
