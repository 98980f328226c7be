r"""Least squares on the base parameters: ordinary and weighted, with %σ and condition number.

With the stacked base regressor :math:`W_b` (:math:`m = N n_v` rows, :math:`r` columns) and
the measured torque less the known part, :math:`y`:

* **OLS**: :math:`\hat\phi = \arg\min\|W_b\phi - y\|^2`, computed from the QR decomposition of
  :math:`[W_b\ y]` (never the normal equations); the residual variance
  :math:`\hat\sigma^2 = \|y - W_b\hat\phi\|^2/(m - r)` and the covariance
  :math:`\hat\sigma^2 (W_b^TW_b)^{-1} = \hat\sigma^2 R^{-1}R^{-T}`.
* **WLS** (Gautier 1997): each joint's rows weighted by :math:`1/\hat\sigma_j`, the standard
  deviation of that joint's OLS residual, then OLS on the weighted rows; the covariance is that
  of the weighted problem.

The filtered residual is correlated over about :math:`f_s/f_c` samples (and the torque noise
of a real arm is rarely white or of constant variance), so the textbook covariance, which
assumes white residuals, would understate σ several times. With ``block`` :math:`B > 1` the
covariance is the sandwich :math:`(W_b^TW_b)^{-1}\,\Omega\,(W_b^TW_b)^{-1}` with the
batch-means estimate :math:`\Omega = \frac{m}{m - r}\sum_{\text{blocks}} g_B g_B^T`,
:math:`g_B = \sum_{k \in B} W_k^T e_k` over consecutive blocks of :math:`B` samples (a
heteroscedasticity-and-autocorrelation-consistent estimate, valid when :math:`B` exceeds the
residual's correlation length and there are many more blocks than parameters).

The relative standard deviation of an estimate is :math:`\%\sigma_i = 100\,\sigma_i/|\hat\phi_i|`
(large: poorly identified). The condition number is that of :math:`W_b` (and of :math:`W_b`
with unit-norm columns, which does not depend on the parameters' units).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

__all__ = ["LeastSquares", "least_squares", "triangular", "unexcited"]


@dataclass
class LeastSquares:
    r"""A least-squares fit on the base parameters.

    Attributes:
        phi: Estimates, shape (r,).
        std: Standard deviations, shape (r,).
        relative_std: %σ, shape (r,) (inf where the estimate is 0).
        covariance: Shape (r, r).
        condition_number: Of :math:`W_b` (weighted rows for WLS).
        condition_number_scaled: Of :math:`W_b` with unit-norm columns.
        sigma: Residual standard deviation per joint [N m], shape (nv,) (the OLS one).
        weights: Row weight per joint (WLS), or ``None`` (OLS).
        block: Samples per block of the covariance estimate (1: white residuals).
        R: Triangular factor of the (weighted) :math:`W_b`, shape (r, r).
        z: :math:`Q^T y` (weighted), shape (r,).
        residual_norm: :math:`\|y - W_b\hat\phi\|` (weighted), the least-squares floor.
        y_norm: :math:`\|y\|` (weighted).
    """

    phi: np.ndarray
    std: np.ndarray
    relative_std: np.ndarray
    covariance: np.ndarray
    condition_number: float
    condition_number_scaled: float
    sigma: np.ndarray
    weights: np.ndarray | None
    R: np.ndarray
    z: np.ndarray
    residual_norm: float
    y_norm: float
    block: int = 1


def _solve(W: np.ndarray, y: np.ndarray):
    r = W.shape[1]
    R_aug = cast(np.ndarray, np.linalg.qr(np.column_stack([W, y]), mode="r"))  # mode="r" returns R alone
    R, z = R_aug[:r, :r], R_aug[:r, r]
    residual = float(abs(R_aug[r, r])) if R_aug.shape[0] > r else 0.0
    phi = np.linalg.solve(R, z) if r else np.zeros(0)
    return phi, R, z, residual


def triangular(W: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(R, z, rho)``: the QR factor of ``W``, :math:`Q^Ty` and the residual norm, from one QR of ``[W y]``."""
    r = W.shape[1]
    R_aug = cast(np.ndarray, np.linalg.qr(np.column_stack([W, y]), mode="r"))  # mode="r" returns R alone
    residual = float(abs(R_aug[r, r])) if R_aug.shape[0] > r else 0.0
    return R_aug[:r, :r], R_aug[:r, r], residual


def unexcited(R: np.ndarray, tolerance: float = 1e-6) -> np.ndarray:
    """Columns of W that W does not hold independently (normalised QR diagonal <= tolerance), indices.

    The QR factor of W with unit-norm columns is R with unit-norm columns (Q is orthonormal),
    so this reads the factor the least squares computes anyway.
    """
    norms = np.linalg.norm(R, axis=0)
    scale = float(np.max(norms)) if norms.size else 0.0
    alive = norms > 1e-12 * max(scale, 1e-300)
    diag = np.abs(np.diag(R)) / np.where(alive, norms, 1.0)
    return np.flatnonzero(~alive | (diag <= tolerance))


def least_squares(
    Wb: np.ndarray,
    y: np.ndarray,
    nv: int,
    *,
    weighted: bool = False,
    factor: tuple[np.ndarray, np.ndarray, float] | None = None,
    block: int = 1,
) -> LeastSquares:
    """OLS (or WLS) on the base regressor.

    Args:
        Wb: Stacked base regressor, shape (N nv, r), rows sample-major.
        y: Measured torque minus the known part, shape (N nv,).
        nv: Joints (to group the rows per joint for WLS and the per-joint σ).
        weighted: Weighted least squares (rows of joint j divided by σ_j of OLS).
        factor: :func:`triangular` of ``(Wb, y)`` when already computed.
        block: Samples per block of the batch-means covariance (1: white residuals assumed).
    """
    m, r = Wb.shape
    if factor is None:
        phi, R, z, residual = _solve(Wb, y)
    else:
        R, z, residual = factor
        phi = np.linalg.solve(R, z)
    res = (y - Wb @ phi).reshape(-1, nv)
    dof = max(m - r, 1)
    per_joint_dof = max(res.shape[0] - r / nv, 1.0)
    sigma = np.sqrt(np.sum(res**2, axis=0) / per_joint_dof)
    weights = None
    y_norm = float(np.linalg.norm(y))
    if weighted:
        floor = 1e-12 * max(float(np.max(sigma)), 1e-300)
        weights = 1.0 / np.maximum(sigma, floor)
        row_w = np.tile(weights, m // nv)
        Ww, yw = Wb * row_w[:, None], y * row_w
        phi, R, z, residual = _solve(Ww, yw)
        y_norm = float(np.linalg.norm(yw))
    Rinv = np.linalg.inv(R) if r else np.zeros((0, 0))
    bread = Rinv @ Rinv.T  # (W^T W)^-1 of the (weighted) rows
    n_samples = m // nv
    if block > 1 and n_samples // block > r:
        Wu = Wb if weights is None else Wb * np.tile(weights, n_samples)[:, None]
        yu = y if weights is None else y * np.tile(weights, n_samples)
        e = yu - Wu @ phi
        g = np.einsum("kjr,kj->kr", Wu.reshape(n_samples, nv, r), e.reshape(n_samples, nv))
        count = n_samples // block
        gb = g[: count * block].reshape(count, block, r).sum(axis=1)
        omega = (gb.T @ gb) * (m / dof) * (n_samples / (count * block))
        cov = bread @ omega @ bread
    else:
        cov = (residual**2 / dof) * bread
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(phi != 0, 100.0 * std / np.abs(phi), np.inf)
    sv = np.linalg.svd(R, compute_uv=False) if r else np.ones(1)
    norms = np.linalg.norm(R, axis=0)
    sv_scaled = np.linalg.svd(R / np.where(norms > 0, norms, 1.0), compute_uv=False) if r else np.ones(1)
    return LeastSquares(
        phi=phi,
        std=std,
        relative_std=rel,
        covariance=cov,
        condition_number=float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf"),
        condition_number_scaled=float(sv_scaled[0] / sv_scaled[-1]) if sv_scaled[-1] > 0 else float("inf"),
        sigma=sigma,
        weights=weights,
        R=R,
        z=z,
        residual_norm=residual,
        y_norm=y_norm,
        block=int(block) if block > 1 and n_samples // block > r else 1,
    )
