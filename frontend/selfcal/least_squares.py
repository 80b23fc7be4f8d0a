"""The least squares of `gyro_fit.py`: the gyro integrated over shifted intervals,
the residuals, their numerical Jacobian, an LM-damped iteratively reweighted
Gauss-Newton, and the information of the rotation with td and bias marginalized."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import exp_so3, log_so3
from ..types import ImuSamples
from .rotations import ImageRotations


class Gyro:
    """Linearly interpolated gyro and its running integral (body frame)."""

    def __init__(self, imu: ImuSamples):
        self.t = imu.timestamps
        self.w = imu.gyro
        steps = 0.5 * (self.w[1:] + self.w[:-1]) * np.diff(self.t)[:, None]
        self.cum = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
        self.rate_hz = imu.rate_hz

    def covers(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return (a >= self.t[0]) & (b <= self.t[-1])

    def mean_rates(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(..., 3) mean rate over [a, b] (exact for the interpolated gyro)."""
        out = np.stack(
            [
                np.interp(b, self.t, self.cum[:, i])
                - np.interp(a, self.t, self.cum[:, i])
                for i in range(3)
            ],
            axis=-1,
        )
        return out / (b - a)[..., None]

    def rotations(self, a: np.ndarray, b: np.ndarray, bias: np.ndarray) -> np.ndarray:
        """(K, 3, 3) body_a_from_body_b: product of exps on a uniform sub-grid."""
        m = int(max(8, np.ceil(2 * np.max(b - a) * self.rate_hz)))
        s = np.linspace(0.0, 1.0, m + 1)
        tau = a[:, None] + (b - a)[:, None] * s[None, :]
        w = np.stack([np.interp(tau, self.t, self.w[:, i]) for i in range(3)], axis=-1)
        w = w - bias
        steps = 0.5 * (w[:, 1:] + w[:, :-1]) * ((b - a) / m)[:, None, None]
        R = np.broadcast_to(np.eye(3), (len(a), 3, 3)).copy()
        for k in range(m):
            R = R @ exp_so3(steps[:, k])
        return R


def residuals(
    gyro: Gyro, rot: ImageRotations, R_bc: np.ndarray, td: float, bias: np.ndarray
) -> np.ndarray:
    """(K, 3) log(R_img^T R_bc^T Rg R_bc), rad."""
    Rg = gyro.rotations(rot.t0 + td, rot.t1 + td, bias)
    pred = R_bc.T @ Rg @ R_bc
    R_img = exp_so3(rot.rotvec)
    return log_so3(np.swapaxes(R_img, 1, 2) @ pred)


def huber_weights(r: np.ndarray, k: float) -> tuple[np.ndarray, float]:
    """(weights (K,), robust sigma of |r| per component) for residuals (K, 3)."""
    norm = np.linalg.norm(r, axis=1)
    # the median of a 3-D Gaussian's norm is 1.538 sigma (chi, 3 degrees of freedom)
    sigma = max(float(np.median(norm)) / 1.538, 1e-9)
    thr = k * sigma * np.sqrt(3.0)
    return np.where(norm <= thr, 1.0, thr / np.maximum(norm, 1e-300)), sigma


@dataclass(frozen=True)
class State:
    R_bc: np.ndarray
    td: float
    bias: np.ndarray


_STEPS = np.array([1e-6, 1e-6, 1e-6, 1e-5, 1e-6, 1e-6, 1e-6])


def _moved(s: State, basis: np.ndarray, x: np.ndarray) -> State:
    """x = (alpha (r,), dtd, dbias (3,)), delta = basis @ alpha."""
    r = basis.shape[1]
    R = s.R_bc @ exp_so3(basis @ x[:r]) if r else s.R_bc
    return State(R, s.td + float(x[r]), s.bias + x[r + 1 :])


def jacobian(
    gyro: Gyro, rot: ImageRotations, s: State, basis: np.ndarray
) -> np.ndarray:
    """(3K, r + 4) central differences of the stacked residuals."""
    n = basis.shape[1] + 4
    steps = np.concatenate([_STEPS[:3][: basis.shape[1]], _STEPS[3:]])
    cols = []
    for p in range(n):
        e = np.zeros(n)
        e[p] = steps[p]
        hi = _moved(s, basis, e)
        lo = _moved(s, basis, -e)
        f_hi = residuals(gyro, rot, hi.R_bc, hi.td, hi.bias)
        f_lo = residuals(gyro, rot, lo.R_bc, lo.td, lo.bias)
        cols.append(((f_hi - f_lo) / (2 * steps[p])).ravel())
    return np.column_stack(cols)


def solve(
    gyro: Gyro,
    rot: ImageRotations,
    start: State,
    basis: np.ndarray,
    huber_k: float,
    max_iterations: int,
) -> tuple[State, int]:
    """Iteratively reweighted, LM-damped Gauss-Newton from `start`."""
    s, lam = start, 1e-4
    it = 0
    while it < max_iterations:
        it += 1
        r = residuals(gyro, rot, s.R_bc, s.td, s.bias)
        w, _ = huber_weights(r, huber_k)
        wc = np.repeat(w, 3)
        J = jacobian(gyro, rot, s, basis)
        H = J.T @ (wc[:, None] * J)
        g = J.T @ (wc * r.ravel())
        cost = float(np.sum(w * np.sum(r * r, axis=1)))
        accepted = False
        for _ in range(10):
            A = H + lam * np.diag(np.diag(H) + 1e-12)
            dx = -np.linalg.solve(A, g)
            cand = _moved(s, basis, dx)
            rc = residuals(gyro, rot, cand.R_bc, cand.td, cand.bias)
            if float(np.sum(w * np.sum(rc * rc, axis=1))) <= cost:
                s, lam, accepted = cand, max(lam / 3, 1e-9), True
                break
            lam *= 4
        small = np.all(
            np.abs(dx) < np.concatenate([[1e-9] * basis.shape[1], [1e-8], [1e-9] * 3])
        )
        if not accepted or small:
            break
    return s, it


def information(
    gyro: Gyro, rot: ImageRotations, s: State, huber_k: float, basis: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """(information J^T W J / sigma^2 of (alpha, td, bias), weights, sigma^2)."""
    r = residuals(gyro, rot, s.R_bc, s.td, s.bias)
    w, _ = huber_weights(r, huber_k)
    J = jacobian(gyro, rot, s, basis)
    wc = np.repeat(w, 3)
    dof = max(J.shape[0] - J.shape[1], 1)
    sigma2 = float(np.sum(wc * r.ravel() ** 2)) / dof
    return J.T @ (wc[:, None] * J) / sigma2, w, sigma2


def rotation_marginal(info: np.ndarray) -> np.ndarray:
    """(3, 3) information of delta with td and bias marginalized (Schur)."""
    A, B, C = info[:3, :3], info[:3, 3:], info[3:, 3:]
    return A - B @ np.linalg.solve(C, B.T)


def axis_sigmas(marginal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sigma per camera axis (3,) rad, eigenvalues ascending, eigenvectors)."""
    lam, V = np.linalg.eigh(0.5 * (marginal + marginal.T))
    inv = 1.0 / np.maximum(lam, 1e-30)
    return np.sqrt((V**2) @ inv), lam, V
