r"""Feedback gains :math:`\Lambda` and :math:`K_D`, and the integrator-step check.

The closed loop of Slotine–Li (and of computed torque) has the error dynamics
:math:`M\dot s + (C + K_D)s = Y\tilde\theta` and :math:`\dot e = s - \Lambda e`; their fastest
linear modes are the eigenvalues of :math:`\hat M^{-1}K_D` and of :math:`\Lambda`. A plain
:math:`K_D` that suits the shoulder makes the light wrist joints stiff, so gains may be given
relative to the nominal mass matrix: :math:`K_D = \omega_s \hat M(q_0)` puts every mode of
:math:`s` at the bandwidth :math:`\omega_s`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from adaptrack.errors import InvalidParameter, StiffnessError

__all__ = ["RK4_STABILITY_LIMIT", "Gains", "StiffnessWarning", "as_spd", "check_step"]

#: RK4's stability interval on the negative real axis: |dt * lambda| <= 2.785.
RK4_STABILITY_LIMIT = 2.785
#: Above this dt * lambda_max the RK4 solution is stable but visibly inaccurate.
RK4_ACCURACY_LIMIT = 0.5


class StiffnessWarning(UserWarning):
    """The gains make the closed loop stiff for the chosen step."""


def as_spd(name: str, value, n: int) -> np.ndarray:
    """A symmetric positive-definite (n, n) matrix from a scalar, a vector (diagonal) or a matrix.

    Raises:
        InvalidParameter: Wrong shape, not symmetric, or not positive definite.
    """
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        matrix = float(array) * np.eye(n)
    elif array.ndim == 1:
        if array.shape != (n,):
            raise InvalidParameter(f"{name}: expected {n} diagonal entries, got {array.shape[0]}")
        matrix = np.diag(array)
    elif array.shape == (n, n):
        matrix = array.copy()
    else:
        raise InvalidParameter(f"{name}: expected a scalar, {n} entries or a {n}x{n} matrix, got shape {array.shape}")
    if not np.all(np.isfinite(matrix)):
        raise InvalidParameter(f"{name}: entries must be finite")
    if not np.allclose(matrix, matrix.T, rtol=1e-12, atol=1e-12):
        raise InvalidParameter(f"{name}: matrix must be symmetric")
    eigenvalues = np.linalg.eigvalsh(matrix)
    if eigenvalues[0] <= 0.0:
        raise InvalidParameter(f"{name}: must be positive definite (smallest eigenvalue {eigenvalues[0]:.6g})")
    return matrix


@dataclass(frozen=True)
class Gains:
    r"""Tracking gains shared by Slotine–Li, computed torque and PD + gravity.

    Attributes:
        Lambda: :math:`\Lambda` in [1/s], SPD, shape (nv, nv); :math:`s = \dot e + \Lambda e`.
        K_D: :math:`K_D` in [N m s/rad], SPD, shape (nv, nv).
    """

    Lambda: np.ndarray
    K_D: np.ndarray

    @classmethod
    def from_values(cls, nv: int, Lambda, K_D) -> Gains:
        """Gains from scalars, diagonals or matrices."""
        return cls(as_spd("Lambda", Lambda, nv), as_spd("K_D", K_D, nv))

    @classmethod
    def from_bandwidth(cls, mass_matrix: np.ndarray, Lambda, bandwidth: float, *, diagonal: bool = False) -> Gains:
        r"""Gains relative to the nominal inertia: :math:`K_D = \omega_s \hat M(q_0)`.

        Args:
            mass_matrix: Nominal :math:`\hat M(q_0)`, shape (nv, nv).
            Lambda: :math:`\Lambda` as scalar, diagonal or matrix [1/s].
            bandwidth: :math:`\omega_s` in [rad/s], > 0.
            diagonal: Use only the diagonal of :math:`\hat M` (a decoupled :math:`K_D`).
        """
        if not (np.isfinite(bandwidth) and bandwidth > 0):
            raise InvalidParameter(f"bandwidth must be a positive number of rad/s, got {bandwidth}")
        inertia = np.diag(np.diag(mass_matrix)) if diagonal else 0.5 * (mass_matrix + mass_matrix.T)
        nv = inertia.shape[0]
        return cls(as_spd("Lambda", Lambda, nv), as_spd("K_D", bandwidth * inertia, nv))

    @property
    def nv(self) -> int:
        """Degrees of freedom."""
        return self.Lambda.shape[0]


def check_step(dt: float, mass_matrix: np.ndarray, gains: Gains, *, context: str = "") -> float:
    r"""Check :math:`dt\,\lambda_{\max}` of the linearized closed loop against RK4's limits.

    The rate is the largest of :math:`\lambda_{\max}(\hat M^{-1} K_D)` and
    :math:`\lambda_{\max}(\Lambda)`. Warns (:class:`StiffnessWarning`) above
    ``RK4_ACCURACY_LIMIT`` and refuses above ``RK4_STABILITY_LIMIT``.

    Args:
        dt: Integration step [s].
        mass_matrix: :math:`\hat M(q)` at a representative configuration, shape (nv, nv).
        gains: The gains.
        context: Prefix for messages (e.g. the controller's name).

    Returns:
        :math:`dt\,\lambda_{\max}`.

    Raises:
        StiffnessError: Past RK4's stability limit.
    """
    rate_s = float(np.max(np.real(np.linalg.eigvals(np.linalg.solve(mass_matrix, gains.K_D)))))
    rate_e = float(np.max(np.linalg.eigvalsh(gains.Lambda)))
    ratio = dt * max(rate_s, rate_e)
    prefix = f"{context}: " if context else ""
    if ratio > RK4_STABILITY_LIMIT:
        safe = RK4_ACCURACY_LIMIT / max(rate_s, rate_e)
        raise StiffnessError(
            f"{prefix}dt * lambda_max(M^-1 K_D, Lambda) = {ratio:.3g} exceeds RK4's stability "
            f"limit {RK4_STABILITY_LIMIT}; use dt <= {safe:.3g} s or lower K_D (or give K_D as a "
            "bandwidth relative to the inertia)"
        )
    if ratio > RK4_ACCURACY_LIMIT:
        warnings.warn(
            f"{prefix}dt * lambda_max(M^-1 K_D, Lambda) = {ratio:.3g} > {RK4_ACCURACY_LIMIT}: "
            "the closed loop is stiff for RK4 at this step; results lose accuracy",
            StiffnessWarning,
            stacklevel=2,
        )
    return ratio
