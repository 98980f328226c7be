r"""Identifiability: base parameters, and the parameter error that the data can see.

Only some combinations of the full parameter vector :math:`\theta` affect the joint torques:
a link's parameters may never move a joint (the first link of a vertical-axis arm has no
gravity torque), or several parameters may act only through a sum (a link's mass and the
inertia of the link before it). The **base parameters** are a minimal set of such
combinations (Gautier & Khalil 1990; Gautier 1991):

.. math:: Y(q,\dot q,\ddot q)\,\theta = Y_b(q,\dot q,\ddot q)\,\phi_b,\qquad
          \phi_b = K\theta,\quad K = [\,1\ \ \beta\,]\,\Pi^T \ \text{(rank } r\text{)}

for every state, where :math:`Y_b` are :math:`r` independent columns of :math:`Y`.

They are computed numerically for any URDF (:func:`base_parameters`): stack the standard
regressor at random states :math:`(q, \dot q, \ddot q)` within the joint position and velocity
limits into :math:`W`, normalise its columns, and run a QR decomposition **without** pivoting
in the natural column order: column :math:`i` is independent iff :math:`|R_{ii}|` exceeds a
tolerance (it is then not a combination of the columns before it). So the base columns are
the earliest possible ones (parameters of later links are regrouped into earlier links', as in
Khalil's symbolic rules), independent of the random draw. The rank is cross-checked with the
SVD of :math:`W`. Then :math:`W_d = W_b\beta` gives the regrouping coefficients
(:math:`\beta` entries below ``1e-9`` relative are structural zeros and are dropped).

Each base parameter is named after its leading (independent) column: ``<link>.<param>`` when
it *is* that parameter, ``<link>.<param>R`` when other parameters are regrouped into it.
:meth:`BaseParameters.report` lists the unidentifiable parameters (no effect on any torque),
the regrouped ones, and each base parameter's terms with their coefficients.

The parameter error *within the identifiable subspace* is :math:`K\tilde\theta`
(:func:`identifiable_error`), or, along one particular trajectory, the projection of
:math:`\tilde\theta` on the row space of that run's stacked regressor (:func:`row_space_projector`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from adaptrack.errors import InvalidParameter
from adaptrack.model.parameters import ParameterSpace
from adaptrack.model.regressor import Dynamics

__all__ = [
    "BaseParameters",
    "base_parameters",
    "identifiable_error",
    "random_states",
    "row_space_projector",
    "stacked_regressor",
]

#: Relative tolerance on |R_ii| of the column-normalised QR (independent column test).
RANK_TOLERANCE = 1e-7
#: Relative size below which a regrouping coefficient is a structural zero.
COEFFICIENT_TOLERANCE = 1e-9
#: Velocity bound [rad/s] used where a joint has no (finite) velocity limit.
DEFAULT_VELOCITY = 3.0


@dataclass(frozen=True)
class BaseParameters:
    r"""A base parameterization :math:`\phi_b = K\theta` of a parameter space.

    Attributes:
        space: The full parameter space.
        columns: Full-space indices that were analysed (all, or without the friction blocks).
        independent: Full-space indices of the base columns, shape (r,), increasing.
        K: Shape (r, space.size); zero outside ``columns``. Row k reads base parameter k.
        names: Base parameter names, shape (r,).
        null_basis: Orthonormal basis of the unidentifiable directions within ``columns``,
            shape (space.size, len(columns) - r).
        singular_values: Of the column-normalised stacked regressor, descending.
        rank: r.
        n_samples: Number of random states stacked.
    """

    space: ParameterSpace
    columns: tuple[int, ...]
    independent: np.ndarray
    K: np.ndarray
    names: tuple[str, ...]
    null_basis: np.ndarray
    singular_values: np.ndarray
    rank: int
    n_samples: int

    @property
    def dependent(self) -> tuple[int, ...]:
        """Analysed full-space indices that are not base columns."""
        chosen = set(self.independent.tolist())
        return tuple(i for i in self.columns if i not in chosen)

    @property
    def unidentifiable(self) -> tuple[str, ...]:
        """Parameters with no effect on any joint torque (zero regressor column)."""
        names = self.space.names
        return tuple(names[i] for i in self.dependent if not np.any(self.K[:, i]))

    @property
    def regrouped(self) -> tuple[str, ...]:
        """Dependent parameters that act through base parameters (regrouped into them)."""
        names = self.space.names
        return tuple(names[i] for i in self.dependent if np.any(self.K[:, i]))

    def terms(self, k: int | str) -> dict[str, float]:
        """Full parameter name -> coefficient of base parameter ``k`` (index or name)."""
        if isinstance(k, str):
            k = self.names.index(k)
        names = self.space.names
        row = self.K[k]
        return {names[i]: float(row[i]) for i in np.flatnonzero(row)}

    def report(self) -> dict:
        """JSON-ready description: rank, base parameters with terms, regrouped, unidentifiable."""
        return {
            "rank": self.rank,
            "n_parameters": len(self.columns),
            "n_samples": self.n_samples,
            "base": [{"name": n, "terms": self.terms(k)} for k, n in enumerate(self.names)],
            "regrouped": list(self.regrouped),
            "unidentifiable": list(self.unidentifiable),
        }

    def describe(self, limit: int | None = None) -> str:
        """Readable text: one line per base parameter, then the unidentifiable ones."""
        lines = [f"{self.rank} base parameters out of {len(self.columns)}:"]
        for k, name in enumerate(self.names[:limit]):
            terms = " ".join(
                f"{'+' if c >= 0 else '-'} {abs(c):.6g}*{n}" if abs(c) != 1.0 else f"{'+' if c >= 0 else '-'} {n}"
                for n, c in self.terms(k).items()
            )
            lines.append(f"  {name} = {terms.lstrip('+ ')}")
        if limit is not None and len(self.names) > limit:
            lines.append(f"  ... ({len(self.names) - limit} more)")
        lines.append(f"unidentifiable ({len(self.unidentifiable)}): {', '.join(self.unidentifiable)}")
        return "\n".join(lines)

    def of(self, theta: np.ndarray) -> np.ndarray:
        r""":math:`\phi_b = K\theta` for one vector (size,) or a stack (N, size)."""
        return np.asarray(theta, float) @ self.K.T


def random_states(
    model,
    count: int,
    rng: np.random.Generator,
    *,
    acceleration: float = 5.0,
    default_velocity: float = DEFAULT_VELOCITY,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` random states (q, q̇, q̈).

    q uniform within the position limits (±π where infinite), q̇ uniform within the velocity
    limits (±``default_velocity`` where infinite), q̈ normal.

    Returns:
        q, dq, ddq, each shape (count, nv).
    """
    from adaptrack.model.robots import finite_joint_limits

    nv = model.nv
    lower, upper, vmax = finite_joint_limits(model, default_velocity)
    q = rng.uniform(lower, upper, size=(count, nv))
    dq = rng.uniform(-vmax, vmax, size=(count, nv))
    ddq = rng.normal(scale=acceleration, size=(count, nv))
    return q, dq, ddq


def stacked_regressor(dynamics: Dynamics, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    r"""Rows of the standard regressor :math:`Y(q_k,\dot q_k,\ddot q_k)` stacked, shape (N nv, columns)."""
    return np.vstack([dynamics.standard_regressor(q[k], dq[k], ddq[k]) for k in range(q.shape[0])])


def base_parameters(
    robot,
    space: ParameterSpace | None = None,
    *,
    friction: bool = True,
    samples: int | None = None,
    seed: int = 0,
    tolerance: float = RANK_TOLERANCE,
) -> BaseParameters:
    """Base parameters of a robot, computed numerically from its regressor.

    Args:
        robot: A :class:`~adaptrack.model.robots.Robot` (or anything with ``model``).
        space: Its parameter space (default ``ParameterSpace.for_robot(robot)``), whose
            optional Coulomb/armature blocks are analysed too.
        friction: Analyse the per-joint blocks (viscous, Coulomb, armature) too; with ``False``
            only the inertial parameters (friction then held by the parameterization).
        samples: Number of random states (default ``max(60, 4 * size / nv)``).
        seed: Seed of the random states (the result does not depend on it, up to tolerance).
        tolerance: Relative threshold on |R_ii| of the column-normalised QR.

    Raises:
        InvalidParameter: The rank test disagrees with the SVD (a badly conditioned sample;
            increase ``samples``), or the regrouping does not reproduce the regressor.
    """
    model = robot.model
    space = ParameterSpace.for_robot(robot) if space is None else space
    nv = int(model.nv)
    columns = np.arange(space.size if friction else space.n_inertial)
    count = samples if samples is not None else max(60, int(np.ceil(4 * space.size / nv)))
    rng = np.random.default_rng(seed)
    dyn = Dynamics.for_space(model, space)
    W = stacked_regressor(dyn, *random_states(model, count, rng))[:, columns]
    norms = np.linalg.norm(W, axis=0)
    scale = float(np.max(norms)) if norms.size else 0.0
    if scale == 0.0:
        raise InvalidParameter("the regressor is identically zero: nothing is identifiable")
    alive = norms > 1e-12 * scale
    Wn = np.zeros_like(W)
    Wn[:, alive] = W[:, alive] / norms[alive]
    R = cast(np.ndarray, np.linalg.qr(Wn, mode="r"))  # LAPACK geqrf, as scipy.linalg.qr(mode="r"), without scipy
    diag = (
        np.abs(np.diag(R))
        if R.shape[0] >= R.shape[1]
        else np.abs(np.concatenate([np.diag(R), np.zeros(R.shape[1] - R.shape[0])]))
    )
    independent_local = np.flatnonzero(alive & (diag > tolerance))
    rank = int(independent_local.size)
    sv = np.linalg.svd(Wn, compute_uv=False)
    rank_svd = int(np.sum(sv > tolerance * sv[0] * max(1.0, np.sqrt(len(columns)))))
    if rank_svd != rank:
        raise InvalidParameter(f"base parameters: QR rank {rank} disagrees with SVD rank {rank_svd}; increase samples")
    dependent_local = np.setdiff1d(np.arange(len(columns)), independent_local)
    Wb = W[:, independent_local]
    beta, *_ = np.linalg.lstsq(Wb, W[:, dependent_local], rcond=None)  # W_d = W_b beta
    # Structural zeros: relative to the size of the terms they multiply.
    nb = np.linalg.norm(Wb, axis=0)[:, None]
    nd = np.maximum(np.linalg.norm(W[:, dependent_local], axis=0)[None, :], 1e-300)
    beta[np.abs(beta) * nb <= COEFFICIENT_TOLERANCE * nd] = 0.0
    beta[:, ~alive[dependent_local]] = 0.0
    residual = np.linalg.norm(Wb @ beta - W[:, dependent_local])
    if residual > 1e-6 * scale * np.sqrt(W.shape[0]):
        raise InvalidParameter(f"base parameters: regrouping residual {residual:.3g} too large; increase samples")
    K = np.zeros((rank, space.size))
    K[np.arange(rank), columns[independent_local]] = 1.0
    K[:, columns[dependent_local]] = beta
    full_names = space.names
    names = []
    for k, i in enumerate(columns[independent_local]):
        grouped = np.count_nonzero(K[k]) > 1
        names.append(f"{full_names[i]}R" if grouped else full_names[i])
    # Orthonormal basis of the null space of K restricted to the analysed columns.
    Ksub = K[:, columns]
    _, s_k, vt = np.linalg.svd(Ksub)
    null_local = vt[rank:].T
    null_basis = np.zeros((space.size, null_local.shape[1]))
    null_basis[columns] = null_local
    return BaseParameters(
        space=space,
        columns=tuple(int(c) for c in columns),
        independent=columns[independent_local].copy(),
        K=K,
        names=tuple(names),
        null_basis=null_basis,
        singular_values=sv,
        rank=rank,
        n_samples=count,
    )


_BASE_CACHE: dict = {}


def _model_key(model) -> bytes:
    """Fingerprint of what the base parameters depend on: kinematics, limits, gravity, parameters."""
    parts = [np.array([model.nq, model.nv, model.njoints], float), np.asarray(model.gravity.linear, float)]
    for placement, inertia in zip(model.jointPlacements, model.inertias):
        parts += [placement.homogeneous.ravel(), inertia.toDynamicParameters()]
    parts += [
        np.asarray(getattr(model, name), float)
        for name in ("lowerPositionLimit", "upperPositionLimit", "velocityLimit", "damping", "armature", "friction")
    ]
    return (
        "|".join(model.joints[i].shortname() for i in range(model.njoints)).encode() + np.concatenate(parts).tobytes()
    )


def cached_base_parameters(robot, space: ParameterSpace | None = None, *, seed: int = 0) -> BaseParameters:
    """:func:`base_parameters` memoized per (model, space, seed).

    A deterministic function of them, so post-hoc diagnostics of repeated runs do not redo the
    SVD/QR. Treat the result as read-only (it is shared).
    """
    space = ParameterSpace.for_robot(robot) if space is None else space
    key = (_model_key(robot.model), space.names, space.coulomb, space.coulomb_epsilon, space.armature, int(seed))
    base = _BASE_CACHE.get(key)
    if base is None:
        if len(_BASE_CACHE) > 64:
            _BASE_CACHE.clear()
        base = _BASE_CACHE[key] = base_parameters(robot, space, seed=seed)
    return base


def identifiable_error(base: BaseParameters, theta_hat: np.ndarray, theta_true: np.ndarray) -> np.ndarray:
    r"""The parameter error in base coordinates, :math:`K(\hat\theta - \theta)`, (r,) or (N, r).

    Zero iff the estimates give the true torques at every state (the unidentifiable part of the
    error is invisible by definition).
    """
    return base.of(np.asarray(theta_hat, float) - np.asarray(theta_true, float))


def row_space_projector(regressors: np.ndarray | Sequence[np.ndarray], rtol: float = 1e-9) -> np.ndarray:
    r"""Orthogonal projector on the row space of stacked regressors, shape (p, p).

    :math:`\Pi\tilde\theta` is the part of a parameter error that the given data (e.g. the
    regressor along one run) can see: :math:`Y_k\tilde\theta = Y_k\Pi\tilde\theta` for every
    stacked :math:`Y_k`.

    Args:
        regressors: Shape (rows, p), or a sequence of (nv, p) blocks.
        rtol: Singular values below ``rtol * s_max`` count as zero.
    """
    W = np.vstack(regressors) if not isinstance(regressors, np.ndarray) else regressors
    if W.size == 0:
        raise InvalidParameter("row_space_projector needs at least one regressor row")
    if W.shape[0] > 2 * W.shape[1]:
        # A long stack: the triangular factor of W = QR has W's singular values and right
        # singular vectors; its SVD is (p, p) instead of (rows, p).
        W = cast(np.ndarray, np.linalg.qr(W, mode="r"))  # mode "r": R alone (NumPy's stubs say a QRResult)
    _, s, vt = np.linalg.svd(W, full_matrices=False)
    keep = s > rtol * (s[0] if s.size and s[0] > 0 else 1.0)
    V = vt[keep].T
    return V @ V.T
