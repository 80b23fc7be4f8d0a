"""Online refinement of cam0's calibration (`calibration.refine`, off by default).

For users without a good calibration (a phone as it comes: issue #14), the smoother
can estimate cam0's camera-IMU extrinsics, and its pinhole intrinsics, from priors
at the written values. The layout keeps every projection factor a native GTSAM
factor:

    C(k)  cam0's world_from_cam pose at keyframe k, tied to the body pose by
          C(k) = X(k) * E  (`rig_factor`, one per keyframe, a tight CustomFactor)
    E(0)  body_from_cam0, shared by the window (prior: the written extrinsics)
    K(0)  cam0's pinhole (fx, fy, s, u0, v0) with `all` (prior: the written one, the
          skew held at 0)

cam0 observations are `GenericProjectionFactorCal3_S2` on (C(k), L(j)) (extrinsics)
or `GeneralSFMFactor2Cal3_S2` on (C(k), L(j), K(0)) (all); cam1's are projection
factors on C(k) through the written cam0_from_cam1 and cam1's written intrinsics
(a stereo rig's relative calibration is the well-measured part). E and K are
re-stamped at every keyframe so the fixed-lag smoother keeps them.

Observability (stated per run from the posterior marginals, `Refinement.summary`):
the extrinsic rotation is seen once the device rotates about two axes (the gyro's
rotation against the camera's), the translation needs rotation too and is weak on
slow motion (it is a lever arm: ~omega x t); the focal lengths need depth
variation or rotation across the field of view, the principal point trades off
with the extrinsic rotation (one pixel ~ 1/f rad) and is the least observed.
A block whose posterior sigma is above half its prior's is reported as not
observed: the prior, not the data, set it.

Approximation: observations are undistorted with the written intrinsics, and the
refined pinhole acts on those undistorted pixels; an error in the distortion
centre (the principal point) leaves a residual of order k1 r^2 times the shift.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import C, E, K, L, X

from frontend.config import StrEnum
from frontend.config_ranges import pos, ranged
from frontend.types import CameraCalibration

from .covariance import pose_covariance
from .factors import calibration, to_pose3
from .window import Contributor, GraphDelta, KeyframeContext, WindowView

camera_key = C
EXTRINSICS = E(0)
INTRINSICS = K(0)
RIG_SIGMA = 1e-4  # C(k) = X(k) * E, rad and m (a constraint, kept well conditioned)


class CalibrationRefinement(StrEnum):
    OFF = "off"
    EXTRINSICS = "extrinsics"
    ALL = "all"

    @classmethod
    def _missing_(cls, value: object) -> CalibrationRefinement | None:
        if value is True:  # YAML's true / false
            return cls.ALL
        if value is False:
            return cls.OFF
        return None


@dataclass(frozen=True, kw_only=True)
class CalibrationConfig:
    refine: CalibrationRefinement = CalibrationRefinement.OFF
    """Refine cam0's calibration online: off, extrinsics (body_from_cam0) or all
    (and cam0's pinhole intrinsics). For a camera without a good calibration; with
    a good one it only adds cost (`backend/vio/calibration.py`)."""
    rotation_sigma_deg: float = ranged(1.0, pos(30))
    """Prior sigma of the written extrinsic rotation, degrees per axis."""
    translation_sigma_m: float = ranged(0.01, pos(1))
    """Prior sigma of the written extrinsic translation, metres per axis."""
    focal_sigma: float = ranged(0.01, pos(0.5))
    """Prior sigma of the written focal lengths, relative (0.01: 1 %)."""
    principal_point_sigma_px: float = ranged(5.0, pos(1000))
    """Prior sigma of the written principal point, pixels."""


def rig_error(
    world_from_body: gtsam.Pose3,
    world_from_cam: gtsam.Pose3,
    body_from_cam: gtsam.Pose3,
    H: list | None = None,
) -> np.ndarray:
    """Log((X E)^-1 C) and, into H, its Jacobians in X, C, E (GTSAM's right
    perturbations): with D = (X E)^-1 C and J = dLog(D),
    dC: J, dX: -J Ad(C^-1 X), dE: -J Ad(D^-1)."""
    D = (world_from_body * body_from_cam).between(world_from_cam)
    err = gtsam.Pose3.Logmap(D)
    if H is not None:
        J = gtsam.Pose3.LogmapDerivative(D)
        H[0] = -J @ world_from_cam.between(world_from_body).AdjointMap()
        H[1] = J
        H[2] = -J @ D.inverse().AdjointMap()
    return err


def rig_factor(k: int, x_key: int) -> gtsam.CustomFactor:
    """C(k) = X(k) * E, to RIG_SIGMA."""

    def error(this, values: gtsam.Values, H) -> np.ndarray:
        X_k = values.atPose3(x_key)
        C_k = values.atPose3(camera_key(k))
        E_0 = values.atPose3(EXTRINSICS)
        return rig_error(X_k, C_k, E_0, H)

    return gtsam.CustomFactor(
        gtsam.noiseModel.Isotropic.Sigma(6, RIG_SIGMA),
        [x_key, camera_key(k), EXTRINSICS],
        error,
    )


class Refinement(Contributor):
    """The calibration variables of one window, their priors and factors; the
    projection factors of cam0 (and cam1) act on its camera poses C(k)."""

    def __init__(self, conf: CalibrationConfig, cameras: tuple[CameraCalibration, ...]):
        self.conf = conf
        self.intrinsics = conf.refine is CalibrationRefinement.ALL
        self.written_E = gtsam.Pose3(np.asarray(cameras[0].body_from_cam, float))
        self.written_K = calibration(cameras[0])
        self.E, self.K = self.written_E, self.written_K  # latest estimates
        self.cam0_from_cam1 = (
            gtsam.Pose3(
                np.linalg.inv(cameras[0].body_from_cam) @ cameras[1].body_from_cam
            )
            if len(cameras) > 1
            else None
        )
        self.K1 = calibration(cameras[1]) if len(cameras) > 1 else None
        self.written = [np.asarray(c.body_from_cam, float) for c in cameras]
        self.estimated = False  # E holds an estimate (read, or carried over)
        self.marginals: dict[int, np.ndarray] = {}

    def prior_sigmas(self) -> tuple[np.ndarray, np.ndarray]:
        """(6,) extrinsics (rad, m) and (5,) intrinsics (fx, fy, s, u0, v0) sigmas."""
        c = self.conf
        e = np.array(
            [np.radians(c.rotation_sigma_deg)] * 3 + [c.translation_sigma_m] * 3
        )
        K_ = self.written_K
        k = np.array(
            [
                c.focal_sigma * K_.fx(),
                c.focal_sigma * K_.fy(),
                1e-6,  # zero skew
                c.principal_point_sigma_px,
                c.principal_point_sigma_px,
            ]
        )
        return e, k

    def carry(self, E: gtsam.Pose3, K: gtsam.Cal3_S2) -> None:
        """Start the variables at earlier estimates (the priors stay at the written
        values)."""
        self.E, self.K, self.estimated = E, K, True

    def estimate(self) -> tuple[gtsam.Pose3, gtsam.Cal3_S2]:
        """cam0's body_from_cam and pinhole as last estimated."""
        return self.E, self.K

    # --- the window's hooks (window.Contributor) -----------------------------------

    def begin(self, t: float, delta: GraphDelta) -> None:
        """A (new) window's calibration variables: priors at the written values, the
        variables at the latest estimates."""
        e_sigma, k_sigma = self.prior_sigmas()
        delta.add(
            gtsam.PriorFactorPose3(
                EXTRINSICS, self.written_E, gtsam.noiseModel.Diagonal.Sigmas(e_sigma)
            )
        )
        delta.insert(EXTRINSICS, self.E, t)
        if self.intrinsics:
            delta.add(
                gtsam.PriorFactorCal3_S2(
                    INTRINSICS,
                    self.written_K,
                    gtsam.noiseModel.Diagonal.Sigmas(k_sigma),
                )
            )
            delta.insert(INTRINSICS, self.K, t)

    def keyframe(self, kf: KeyframeContext, delta: GraphDelta) -> None:
        """Keyframe k's camera pose C(k) and its rig factor; keeps E, K alive."""
        k, t = kf.k, kf.t
        delta.insert(camera_key(k), gtsam.Pose3(kf.world_from_body) * self.E, t)
        delta.add(rig_factor(k, X(k)))
        delta.stamps[EXTRINSICS] = t
        if self.intrinsics:
            delta.stamps[INTRINSICS] = t

    def read(self, est: gtsam.Values, k: int = -1) -> None:
        """Take the latest estimates."""
        if est.exists(EXTRINSICS):
            self.E = est.atPose3(EXTRINSICS)
        if self.intrinsics and est.exists(INTRINSICS):
            self.K = est.atCal3_S2(INTRINSICS)
        self.estimated = True

    def batch_initial(self, initial: gtsam.Values, window: WindowView) -> None:
        for key in initial.keys():  # noqa: SIM118 (gtsam.Values is not iterable)
            sym = gtsam.Symbol(key)
            if chr(sym.chr()) == "c":  # at the latest refined extrinsics
                pose = to_pose3(window.image_pose(sym.index())) * self.E
                initial.update(key, pose)
        if initial.exists(EXTRINSICS):
            initial.update(EXTRINSICS, self.E)
        if initial.exists(INTRINSICS):
            initial.update(INTRINSICS, self.K)

    def take_batch(self, result: gtsam.Values) -> None:
        self.read(result)

    # --- projections (landmarks.CameraProjections) ---------------------------------

    def projection(
        self,
        k: int,
        j: int,
        cam: int,
        pixel: np.ndarray,
        noise: gtsam.noiseModel.Base,
    ) -> gtsam.NonlinearFactor:
        """The projection factor of landmark j in camera `cam` at keyframe k."""
        if cam == 0 and self.intrinsics:
            return gtsam.GeneralSFMFactor2Cal3_S2(
                pixel, noise, camera_key(k), L(j), INTRINSICS
            )
        if cam == 0:
            return gtsam.GenericProjectionFactorCal3_S2(
                pixel, noise, camera_key(k), L(j), self.written_K, gtsam.Pose3()
            )
        assert self.cam0_from_cam1 is not None and self.K1 is not None
        return gtsam.GenericProjectionFactorCal3_S2(
            pixel, noise, camera_key(k), L(j), self.K1, self.cam0_from_cam1
        )

    def body_from_cams(self) -> list[np.ndarray]:
        """The latest body_from_cam of each camera, (4, 4): as written until E holds
        an estimate; cameras past cam1 keep theirs (they have no factors here)."""
        if not self.estimated:
            return self.written
        out = [self.E.matrix()]
        if self.cam0_from_cam1 is not None:
            out.append((self.E * self.cam0_from_cam1).matrix())
        return out + self.written[2:]

    def read_marginals(
        self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values
    ) -> None:
        """Posterior covariances of E (and K) at the end (once): the window's
        factors with what the smoother folded in from every keyframe it
        marginalized since the segment (or its last restart) began."""
        keys = [EXTRINSICS] + ([INTRINSICS] if self.intrinsics else [])
        for key in keys:
            if values.exists(key):
                self.marginals[key] = pose_covariance(graph, values, key)

    def summary(
        self,
        graph: gtsam.NonlinearFactorGraph | None = None,
        values: gtsam.Values | None = None,
    ) -> dict:
        """What was refined, by how much, and whether the data saw it (metrics); the
        posterior sigmas from the window's `graph` at `values` (read once)."""
        if not self.marginals and graph is not None and values is not None:
            self.read_marginals(graph, values)
        e_sigma, k_sigma = self.prior_sigmas()
        change = gtsam.Pose3.Logmap(self.written_E.between(self.E))
        out: dict = {
            "refine": str(self.conf.refine),
            "body_from_cam0": self.E.matrix().tolist(),
            # cam1 moves with cam0 (the rig's relative calibration is kept)
            "body_from_cams": [T.tolist() for T in self.body_from_cams()],
            "rotation_change_deg": float(np.degrees(np.linalg.norm(change[:3]))),
            "translation_change_m": (
                self.E.translation() - self.written_E.translation()
            ).tolist(),
        }
        cov = self.marginals.get(EXTRINSICS)
        if cov is not None:
            sigma = np.sqrt(np.diag(cov))
            out["rotation_sigma_deg"] = np.degrees(sigma[:3]).tolist()
            out["translation_sigma_m"] = sigma[3:].tolist()
            out["rotation_observed"] = bool(np.all(sigma[:3] < 0.5 * e_sigma[:3]))
            out["translation_observed"] = bool(np.all(sigma[3:] < 0.5 * e_sigma[3:]))
        if self.intrinsics:
            K_ = self.K
            out["intrinsics"] = [K_.fx(), K_.fy(), K_.px(), K_.py()]
            cov = self.marginals.get(INTRINSICS)
            if cov is not None:
                sigma = np.sqrt(np.diag(cov))[[0, 1, 3, 4]]
                out["intrinsics_sigma"] = sigma.tolist()
                prior = k_sigma[[0, 1, 3, 4]]
                out["focal_observed"] = bool(np.all(sigma[:2] < 0.5 * prior[:2]))
                out["principal_point_observed"] = bool(
                    np.all(sigma[2:] < 0.5 * prior[2:])
                )
        return out
