r"""Physically consistent fits: every body a realizable rigid body (pseudo-inertia LMI).

The least-squares fit of the base parameters says nothing about the bodies behind them; one
of them may have a negative mass, or an inertia no mass distribution has, and then
:math:`M(q)` may be indefinite. A **physically consistent** fit solves, over the full vector
:math:`x` (every unknown body's ten parameters and the friction coefficients),

.. math:: \min_x\ \frac{\|W_b K x - y\|^2}{\rho^2} + \lambda\sum_b d(J_b(x), J_b^{\mathrm{prior}})
          \quad\text{s.t.}\quad J_b(x) \succeq \epsilon\,\mathbb 1_4,\
          m_b^{\min} \le m_b \le m_b^{\max},\ f_v \ge 0,\ f_c \ge 0,

a semidefinite program (Wensing, Kim & Slotine 2017; Sousa & Cortesão 2019), with
:math:`\rho` the least-squares residual norm (floored at :math:`10^{-3}\|y\|`): the data term
exceeds its least-squares value by 1 where the squared residual has doubled, so :math:`\lambda`
says how much residual the prior may cost. The data term is
the least-squares objective itself, written with the triangular factor of the base regressor
(:math:`\|W_bKx - y\|^2 = \|RKx - Q^Ty\|^2 + \rho^2`), so the program's size does not grow with
the log. Its distance :math:`d` to a prior (the URDF):

* ``logdet``: the Bregman divergence of :math:`-\log\det J` (the log-det or Stein divergence of
  the geometric identification literature, Lee & Park 2018),
  :math:`\log\det J_p - \log\det J + \operatorname{tr}(J_p^{-1}J) - 4`;
* ``euclidean``: :math:`\|J - J_p\|_F^2`.

Without a prior a tie-breaker :math:`10^{-6}\|J - J_{\mathrm{URDF}}\|_F^2` picks, among the
fits of (nearly) equal residual, the one nearest the URDF (the base parameters leave the
other directions free). Solved with cvxpy and Clarabel (SCS if Clarabel fails), both
open-source.

For a payload on a known arm the fit is a rigid body **by construction**: the log-Cholesky
parameterization :math:`J = LL^T + \epsilon\mathbb 1_4`, :math:`L` lower-triangular with diagonal :math:`e^{\alpha}`
(Rucker & Wensing 2022), ten unconstrained numbers, fitted by nonlinear least squares
(:func:`scipy.optimize.least_squares`) from the least-squares estimate made physical; it needs
no conic solver.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np

from adaptrack.errors import AdaptrackError
from adaptrack.identify.problem import Problem
from adaptrack.model.physical import PSEUDO_INERTIA_BASIS, from_pseudo_inertia, pseudo_inertia

__all__ = ["ConsistentFit", "MissingSolver", "PRIOR_DISTANCES", "consistent_fit", "payload_fit"]

#: Distances to the prior.
PRIOR_DISTANCES = ("logdet", "euclidean")
#: Floor of the data term's scale, relative to the torque's norm (a noise-free log has rho ~ 0).
DATA_FLOOR = 1e-3
#: Weight of the tie-breaker toward the URDF when no prior is asked for.
TIE_BREAK = 1e-6
INSTALL_HINT = "pip install 'adaptrack[identify]'"


class MissingSolver(AdaptrackError):
    """cvxpy (and Clarabel) are not installed: the physically consistent fit needs them."""


@dataclass
class ConsistentFit:
    r"""A physically consistent estimate.

    Attributes:
        x: The unknowns, shape (p,).
        relative_error: :math:`\|\tau - \hat\tau\|/\|\tau\|` on the identification logs (set by the pipeline;
            the solver's own is relative to the unknown part of the torque).
        min_eigenvalues: Smallest pseudo-inertia eigenvalue per unknown body, shape (b,).
        solver: ``"CLARABEL"``, ``"SCS"`` or ``"log-cholesky"``.
        status: The solver's status.
        seconds: Solve time [s].
        options: What was asked (prior, weight, margin, mass bounds).
    """

    x: np.ndarray
    relative_error: float
    min_eigenvalues: np.ndarray
    solver: str
    status: str
    seconds: float
    options: dict


def consistent_fit(
    problem: Problem,
    K: np.ndarray,
    R: np.ndarray,
    z: np.ndarray,
    residual_floor: float,
    y_norm: float,
    *,
    prior: str | None = None,
    distance: str = "logdet",
    weight: float = 1e-3,
    margin: float = 1e-6,
    mass_bounds: float | None = None,
    solver: str | None = None,
) -> ConsistentFit:
    r"""The LMI-constrained fit (cvxpy).

    Args:
        problem: The problem (its ``prior`` is the URDF's values).
        K: Base map, shape (r, p).
        R, z: Triangular factor and :math:`Q^Ty` of the base regressor, (r, r) and (r,).
        residual_floor: :math:`\rho`, the least-squares residual norm.
        y_norm: :math:`\|y\|`.
        prior: ``"urdf"`` or ``None``.
        distance: One of :data:`PRIOR_DISTANCES`.
        weight: :math:`\lambda`.
        margin: :math:`\epsilon` [kg, kg m^2] of :math:`J \succeq \epsilon 1`.
        mass_bounds: Relative bound: each unknown body's mass within
            :math:`(1 \pm b)` times the URDF's (``None``: only :math:`m \ge 0` via the LMI).
        solver: ``"CLARABEL"`` (default, SCS on failure) or ``"SCS"``.

    Raises:
        MissingSolver: cvxpy is not installed.
        AdaptrackError: Both solvers fail, or a bad option.
    """
    try:
        import cvxpy as cp
    except ImportError:
        raise MissingSolver(f"the physically consistent fit needs cvxpy and Clarabel: {INSTALL_HINT}") from None
    if distance not in PRIOR_DISTANCES:
        raise AdaptrackError(f"--prior-distance {distance}: allowed values: {', '.join(PRIOR_DISTANCES)}")
    if prior not in (None, "none", "urdf"):
        raise AdaptrackError(f"--prior {prior}: allowed values: urdf, none")
    if problem.payload_frame is None and prior == "urdf" and distance == "logdet":
        for i, label in enumerate(problem.body_labels):
            if np.linalg.eigvalsh(pseudo_inertia(problem.prior[problem.body_slices[i]]))[0] <= 0:
                raise AdaptrackError(
                    f"--prior urdf: the URDF's body {label} is not strictly physical; use --prior-distance euclidean"
                )
    A, b = R @ K, z
    # The data term relative to the least-squares residual (floored at 1e-3 of the torque), so
    # that lambda weighs the prior against what the data can still explain.
    scale = max(residual_floor, DATA_FLOOR * y_norm, 1e-300)
    A, b = A / scale, b / scale
    p = problem.size
    # Columns of A scaled to unit norm: the parameters span kg to 1e-4 kg m^2.
    col = np.linalg.norm(A, axis=0)
    col = np.where(col > 1e-12 * max(col.max(), 1e-300), col, 1.0)
    u = cp.Variable(p)
    x = cp.multiply(1.0 / col, u)
    data_term = cp.sum_squares((A / col) @ u - b)
    E = PSEUDO_INERTIA_BASIS.reshape(10, 16)
    constraints = []
    regular = 0
    use_prior = prior == "urdf"
    lam = float(weight) if use_prior else TIE_BREAK
    for sl in problem.body_slices:
        xb = x[sl]
        J = cp.reshape(E.T @ xb, (4, 4), order="C")
        constraints.append((J + J.T) / 2 - margin * np.eye(4) >> 0)
        ref = problem.prior[sl] if problem.payload_frame is None else np.zeros(10)
        Jp = pseudo_inertia(ref)
        if use_prior and distance == "logdet":
            Jp_inv = np.linalg.inv(Jp)
            regular = regular + (-cp.log_det((J + J.T) / 2) + cp.trace(Jp_inv @ J)) - (-np.linalg.slogdet(Jp)[1] + 4.0)
        else:
            regular = regular + cp.sum_squares(J - Jp)
        if mass_bounds is not None and problem.payload_frame is None:
            m0 = problem.prior[sl][0]
            constraints += [xb[0] >= (1 - mass_bounds) * m0, xb[0] <= (1 + mass_bounds) * m0]
    for term in ("viscous", "coulomb"):
        if term in problem.friction.terms:
            constraints.append(x[problem.friction_slice(term)] >= 0)
    objective = cp.Minimize(data_term + lam * regular)
    program = cp.Problem(objective, constraints)
    order = [solver.upper()] if solver else ["CLARABEL", "SCS"]
    started = _time.perf_counter()
    used, status, last = None, "not solved", None
    for name in order:
        try:
            program.solve(solver=name)
        except (cp.error.SolverError, cp.error.DCPError, ValueError) as exc:
            last = exc
            continue
        status = str(program.status)
        if status in ("optimal", "optimal_inaccurate") and u.value is not None:
            used = name
            break
    seconds = _time.perf_counter() - started
    if used is None:
        raise AdaptrackError(
            f"physically consistent fit: no solver succeeded ({', '.join(order)}; status {status}"
            f"{'; ' + str(last) if last else ''})"
        )
    xv = np.asarray(u.value, float) / col
    rel = _relative_error(A * scale, b * scale, xv, residual_floor, y_norm)
    mins = np.array([np.linalg.eigvalsh(pseudo_inertia(xv[sl]))[0] for sl in problem.body_slices])
    options = {
        "prior": prior or "none",
        "distance": distance if use_prior else "euclidean (tie-breaker)",
        "weight": lam,
        "lmi_margin": margin,
        "mass_bounds": mass_bounds,
    }
    return ConsistentFit(xv, rel, mins, used, status, seconds, options)


def _relative_error(A, b, x, floor, y_norm) -> float:
    r""":math:`\|y - Wx\|/\|y\|` from the triangular form: :math:`\sqrt{\|Ax - b\|^2 + \rho^2}/\|y\|`."""
    return float(np.sqrt(np.sum((A @ x - b) ** 2) + floor**2) / max(y_norm, 1e-300))


def _tril():
    return np.tril_indices(4)


def _cholesky_params(J: np.ndarray) -> np.ndarray:
    L = np.linalg.cholesky(J)
    rows, cols = _tril()
    values = L[rows, cols].copy()
    diag = rows == cols
    values[diag] = np.log(values[diag])
    return values


def _from_cholesky(alpha: np.ndarray, margin: float = 0.0) -> np.ndarray:
    r"""Ten parameters of :math:`J = LL^T + \epsilon 1` (positive definite for every ``alpha``)."""
    rows, cols = _tril()
    L = np.zeros((4, 4))
    values = np.array(alpha, float)
    diag = rows == cols
    values[diag] = np.exp(np.clip(values[diag], -60.0, 30.0))  # trial steps of the solver stay finite
    L[rows, cols] = np.clip(values, -1e12, 1e12)
    return from_pseudo_inertia(L @ L.T + margin * np.eye(4))


def payload_fit(
    problem: Problem,
    K: np.ndarray,
    R: np.ndarray,
    z: np.ndarray,
    residual_floor: float,
    y_norm: float,
    x_ls: np.ndarray,
    *,
    margin: float = 1e-6,
) -> ConsistentFit:
    r"""The payload as a rigid body by construction (log-Cholesky), fitted by nonlinear least squares.

    Args:
        problem: A payload-only problem.
        K, R, z, residual_floor, y_norm: As for :func:`consistent_fit`.
        x_ls: The least-squares estimate (full vector), the starting point once made physical.
        margin: :math:`\epsilon` [kg, kg m^2]: the pseudo-inertia is at least this times the identity.
    """
    from scipy.optimize import least_squares as nonlinear_least_squares

    A, b = R @ K, z
    start = np.array(x_ls, float)
    values, vectors = np.linalg.eigh(pseudo_inertia(start[:10]))
    values = np.maximum(values - margin, max(margin, 1e-9 * max(values[-1], 1e-12)))
    alpha0 = _cholesky_params((vectors * values) @ vectors.T)  # J0 - eps 1, positive definite
    n_f = problem.size - 10
    lower = np.full(problem.size, -np.inf)
    for term in ("viscous", "coulomb"):
        if term in problem.friction.terms:
            sl = problem.friction_slice(term)
            lower[sl] = 0.0
            start[sl] = np.maximum(start[sl], 1e-9)
    scale = max(y_norm, 1e-300)

    def unknowns(v):
        return np.concatenate([_from_cholesky(v[:10], margin), v[10:]])

    def residual(v):
        return (A @ unknowns(v) - b) / scale

    started = _time.perf_counter()
    v0 = np.concatenate([alpha0, start[10:]])
    bounds = (np.concatenate([np.full(10, -np.inf), lower[10:]]), np.full(10 + n_f, np.inf))
    out = nonlinear_least_squares(
        residual, v0, bounds=bounds, method="trf", x_scale="jac", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000
    )
    x = unknowns(out.x)
    seconds = _time.perf_counter() - started
    rel = _relative_error(A, b, x, residual_floor, y_norm)
    mins = np.array([np.linalg.eigvalsh(pseudo_inertia(x[:10]))[0]])
    return ConsistentFit(
        x,
        rel,
        mins,
        "log-cholesky",
        "converged" if out.success else out.message,
        seconds,
        {"parameterization": "log-Cholesky J = L L^T + eps 1", "lmi_margin": margin},
    )
