r"""Physical consistency of inertial parameters: the 4×4 pseudo-inertia and its log-det geometry.

One rigid body's ten inertial parameters (Pinocchio's order, about the body frame origin)

.. math:: \theta = [m,\ h_x,\ h_y,\ h_z,\ I_{xx},\ I_{xy},\ I_{yy},\ I_{xz},\ I_{yz},\ I_{zz}],
          \qquad h = m c,

are those of a real (realizable) rigid body iff the **pseudo-inertia**

.. math:: J(\theta) = \begin{bmatrix} \Sigma & h \\ h^T & m \end{bmatrix},\qquad
          \Sigma = \tfrac12\operatorname{tr}(I)\,\mathbb 1 - I
          = \int \! x x^T \rho(x)\,dV

is positive definite (Wensing, Kim & Slotine 2017): this is stronger than :math:`m > 0`,
:math:`I \succ 0` and the triangle inequalities, and :math:`J` is *linear* in :math:`\theta`,
:math:`J(\theta) = \sum_a \theta_a E_a`.

The barrier :math:`\psi(\theta) = -\log\det J(\theta)` gives the set a Riemannian / Bregman
geometry (Lee, Kwon & Park 2018; Lee, Wensing & Park 2019):

.. math:: D_\psi(\theta\,\|\,\hat\theta) = \psi(\theta) - \psi(\hat\theta)
          - \nabla\psi(\hat\theta)^T(\theta - \hat\theta)
          = \log\frac{\det \hat J}{\det J} + \operatorname{tr}(\hat J^{-1} J) - 4 \;\ge 0,

.. math:: \nabla\psi(\theta)_a = -\operatorname{tr}(J^{-1}E_a),\qquad
          \nabla^2\psi(\theta)_{ab} = \operatorname{tr}(J^{-1}E_a J^{-1}E_b).

:math:`D_\psi` is the log-det (Stein) divergence of the two pseudo-inertias; it is infinite on
the boundary of the physical set, which is what keeps the physically consistent adaptation law
(:class:`~adaptrack.control.laws.PhysicallyConsistent`) inside it.

Everything here takes plain arrays of ten numbers (``theta10``) or stacks of them (shape
(..., 10)); the results agree with Pinocchio's ``pin.PseudoInertia`` (checked in the tests).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PSEUDO_INERTIA_BASIS",
    "from_pseudo_inertia",
    "is_physical",
    "logdet_divergence",
    "logdet_gradient",
    "logdet_hessian",
    "logdet_hessian_solve",
    "min_eigenvalue",
    "pseudo_inertia",
]


def _basis() -> np.ndarray:
    r""":math:`E_a`, shape (10, 4, 4), with :math:`J(\theta) = \sum_a \theta_a E_a`."""
    E = np.zeros((10, 4, 4))
    E[0, 3, 3] = 1.0  # m
    for k in range(3):  # h_k
        E[1 + k, k, 3] = E[1 + k, 3, k] = 1.0
    # Sigma = tr(I)/2 * 1 - I; I entries in Pinocchio order xx, xy, yy, xz, yz, zz.
    diag = {4: 0, 6: 1, 9: 2}  # I_xx, I_yy, I_zz -> axis
    for a, axis in diag.items():
        for k in range(3):
            E[a, k, k] = 0.5 if k != axis else -0.5
    for a, (i, j) in {5: (0, 1), 7: (0, 2), 8: (1, 2)}.items():  # I_xy, I_xz, I_yz
        E[a, i, j] = E[a, j, i] = -1.0
    return E


#: :math:`E_a` of the linear map :math:`\theta \mapsto J(\theta)`, shape (10, 4, 4).
PSEUDO_INERTIA_BASIS = _basis()
_BASIS_FLAT = PSEUDO_INERTIA_BASIS.reshape(10, 16)
#: Inverse map (least squares is exact on symmetric matrices): 16 entries of J -> theta.
_INVERSE_FLAT = np.linalg.pinv(_BASIS_FLAT)


def pseudo_inertia(theta10) -> np.ndarray:
    r"""The pseudo-inertia :math:`J(\theta)`, shape (..., 4, 4), of one body or a stack.

    Args:
        theta10: Ten inertial parameters (Pinocchio's order), shape (..., 10).

    """
    theta = np.asarray(theta10, dtype=float)
    if theta.shape[-1] != 10:
        raise ValueError(f"expected 10 inertial parameters per body, got shape {theta.shape}")
    return (theta @ _BASIS_FLAT).reshape(theta.shape[:-1] + (4, 4))


def from_pseudo_inertia(J) -> np.ndarray:
    r""":math:`\theta` from a symmetric pseudo-inertia, shape (..., 10) (inverse of the above)."""
    J = np.asarray(J, dtype=float)
    sym = 0.5 * (J + np.swapaxes(J, -1, -2))
    return sym.reshape(sym.shape[:-2] + (16,)) @ _INVERSE_FLAT


def min_eigenvalue(theta10) -> np.ndarray | float:
    r"""Smallest eigenvalue of :math:`J(\theta)` [kg m²-ish units mixed with kg], shape (...)."""
    values = np.linalg.eigvalsh(pseudo_inertia(theta10))[..., 0]
    return float(values) if np.ndim(values) == 0 else values


def is_physical(theta10, tol: float = 0.0) -> bool | np.ndarray:
    r"""Whether :math:`J(\theta) \succ 0`, i.e. :math:`\lambda_{\min}(J) > \text{tol}`.

    Args:
        theta10: One body (10,) or a stack (..., 10).
        tol: Eigenvalue floor; ``0`` is the mathematical boundary. A small positive value
            (e.g. ``1e-9``) guards against rounding.

    Returns:
        A bool for one body, a bool array for a stack.

    """
    ok = np.asarray(min_eigenvalue(theta10)) > tol
    return bool(ok) if ok.ndim == 0 else ok


def _logdet(J: np.ndarray) -> np.ndarray:
    sign, value = np.linalg.slogdet(J)
    return np.where(sign > 0, value, -np.inf)


def logdet_divergence(theta10, theta10_ref) -> np.ndarray | float:
    r"""Bregman divergence of :math:`\psi = -\log\det J`, :math:`D_\psi(\theta\,\|\,\theta_r)`.

    .. math:: D = \log\det J_r - \log\det J + \operatorname{tr}(J_r^{-1}J) - 4,
              \quad J_r = J(\theta_{\mathrm{ref}})

    Non-negative, zero iff equal, ``inf`` when either body is not physical. In the adaptive law's
    Lyapunov function ``theta10`` is the truth and ``theta10_ref`` the estimate.

    Args:
        theta10: Shape (..., 10).
        theta10_ref: Shape (..., 10) (broadcast against ``theta10``).

    """
    J = pseudo_inertia(theta10)
    J_ref = pseudo_inertia(theta10_ref)
    J, J_ref = np.broadcast_arrays(J, J_ref)
    ld, ld_ref = _logdet(J), _logdet(J_ref)
    bad = ~(np.isfinite(ld) & np.isfinite(ld_ref))
    safe_ref = np.where(bad[..., None, None], np.eye(4), J_ref)
    trace = np.trace(np.linalg.solve(safe_ref, J), axis1=-2, axis2=-1)
    value = np.where(bad, np.inf, ld_ref - ld + trace - 4.0)
    value = np.maximum(value, 0.0)  # rounding below zero near equality
    return float(value) if value.ndim == 0 else value


def logdet_gradient(theta10) -> np.ndarray:
    r""":math:`\nabla\psi(\theta)_a = -\operatorname{tr}(J^{-1}E_a)`, shape (..., 10)."""
    K = np.linalg.inv(pseudo_inertia(theta10))
    return -np.einsum("...ij,aji->...a", K, PSEUDO_INERTIA_BASIS)


def logdet_hessian(theta10) -> np.ndarray:
    r"""Hessian :math:`\nabla^2\psi_{ab} = \operatorname{tr}(J^{-1}E_aJ^{-1}E_b)`, (..., 10, 10).

    Symmetric positive definite wherever :math:`J \succ 0`: the Riemannian metric of the
    natural-gradient (mirror-descent) adaptation law.
    """
    K = np.linalg.inv(pseudo_inertia(theta10))
    KE = np.einsum("...ij,ajk->...aik", K, PSEUDO_INERTIA_BASIS)
    return np.einsum("...aij,...bji->...ab", KE, KE)


#: The dual map of :math:`\theta \mapsto J(\theta)`: ten numbers :math:`v_a = \operatorname{tr}(E_aS)`
#: back to the symmetric :math:`S` (16 entries), shape (16, 10). The pseudo-inverse of
#: ``_BASIS_FLAT`` is exact here too: the rows of ``_BASIS_FLAT`` span the symmetric matrices.
DUAL_INVERSE_FLAT = _INVERSE_FLAT


def logdet_hessian_solve(theta10, vector) -> np.ndarray:
    r""":math:`(\nabla^2\psi(\theta))^{-1} v` in closed form, shape (..., 10), no factorization.

    :math:`\nabla^2\psi\,x = v` reads :math:`\operatorname{tr}(E_a\,J^{-1}XJ^{-1}) = v_a` with
    :math:`X = J(x)`; so :math:`J^{-1}XJ^{-1} = S` with :math:`\operatorname{tr}(E_aS) = v_a`,
    and :math:`X = J\,S\,J`: the inverse metric of the log-det barrier is
    :math:`S \mapsto JSJ` (Lee, Kwon & Park 2018). Two 4×4 products instead of a 10×10 solve,
    and no loss to the Hessian's conditioning (which is that of :math:`J` squared).

    Args:
        theta10: Ten inertial parameters per body, shape (..., 10), physical (:math:`J \succ 0`).
        vector: :math:`v`, shape (..., 10).
    """
    J = pseudo_inertia(theta10)
    S = (np.asarray(vector, dtype=float) @ DUAL_INVERSE_FLAT.T).reshape(J.shape)
    return from_pseudo_inertia(J @ S @ J)
