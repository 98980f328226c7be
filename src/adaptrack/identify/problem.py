r"""The identification problem: the stacked regressor of a log, with friction columns.

The joint torques are linear in the unknown parameters,

.. math:: \tau_k = Y(q_k,\dot q_k,\ddot q_k)\,\theta + F(\dot q_k)\,\theta_f + \tau_{\mathrm{known},k},

with :math:`Y` Pinocchio's joint-torque regressor (the standard one: measured velocity and
acceleration, no reference signals), :math:`\theta` the ten inertial parameters of every
unknown body (Pinocchio's order, about the joint frame origin, joint axes; for a payload:
about the payload *frame's* origin, in its axes) and :math:`F` the per-joint friction columns:

* ``viscous``: :math:`\dot q_j`, coefficient :math:`f_{v,j}` [N m s/rad];
* ``coulomb``: :math:`\operatorname{sign}(\dot q_j)`, or :math:`\tanh(\dot q_j/\varepsilon)`
  with a smoothing :math:`\varepsilon > 0` [rad/s] (the plant's friction law), :math:`f_{c,j}` [N m];
* ``offset``: :math:`1`, a constant torque :math:`\tau_{o,j}` [N m] (sensor offset, an
  asymmetry of the Coulomb friction).

What is unknown: every body (the whole arm), a named subset of bodies (the others are held at
the URDF's values and enter :math:`\tau_{\mathrm{known}}`), or a payload on a known arm
(``payload_frame``): ten parameters about the frame's origin; their columns are the carrying
body's columns times the fixed linear map :math:`\theta_{\mathrm{joint}} = T\theta_{\mathrm{frame}}`,
:math:`J_{\mathrm{joint}} = H J_{\mathrm{frame}} H^T` with :math:`H` the frame's placement and
:math:`J` the pseudo-inertia.

The base parameters of the chosen columns are computed as :mod:`adaptrack.model.identifiability`
does (random states within the limits, column-normalised QR without pivoting, so the earliest
columns are kept and the later ones regrouped into them): :math:`W = W_b K`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
import pinocchio as pin

from adaptrack.errors import InvalidParameter, NameNotFound
from adaptrack.identify.log import LogError
from adaptrack.model.identifiability import COEFFICIENT_TOLERANCE, RANK_TOLERANCE, random_states
from adaptrack.model.parameters import DEFAULT_COULOMB_EPSILON, INERTIAL_NAMES
from adaptrack.model.physical import PSEUDO_INERTIA_BASIS, from_pseudo_inertia, pseudo_inertia

__all__ = ["FRICTION_TERMS", "Base", "Friction", "Problem", "structural_base"]

#: The per-joint friction terms, in column order.
FRICTION_TERMS = ("viscous", "coulomb", "offset")
#: Relative joint motion (range of q, rad) below which a joint counts as not moving.
STILL_RANGE = 1e-6


@dataclass(frozen=True)
class Friction:
    r"""Which friction terms are identified, per joint.

    Attributes:
        terms: A subset of :data:`FRICTION_TERMS` (in that order).
        smoothing: :math:`\varepsilon` [rad/s] of the Coulomb column :math:`\tanh(\dot q/\varepsilon)`;
            ``0``: :math:`\operatorname{sign}(\dot q)`.
    """

    terms: tuple[str, ...] = FRICTION_TERMS
    smoothing: float = DEFAULT_COULOMB_EPSILON

    @classmethod
    def parse(cls, text: str | None, smoothing: float | None = None) -> Friction:
        """From ``"viscous,coulomb,offset"`` (``""`` or ``"none"``: no friction)."""
        eps = DEFAULT_COULOMB_EPSILON if smoothing is None else float(smoothing)
        if text is None:
            return cls(FRICTION_TERMS, eps)
        items = [t.strip() for t in text.split(",") if t.strip() and t.strip() != "none"]
        for item in items:
            if item not in FRICTION_TERMS:
                raise InvalidParameter(f"--friction: unknown term '{item}'; allowed: {', '.join(FRICTION_TERMS)}, none")
        return cls(tuple(t for t in FRICTION_TERMS if t in items), eps)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.smoothing) and self.smoothing >= 0):
            raise InvalidParameter(f"--coulomb-smoothing {self.smoothing}: rad/s >= 0 (0: sign)")

    def columns(self, dq: np.ndarray) -> list[np.ndarray]:
        """Per term, the column values, each shape dq.shape."""
        out = []
        for term in self.terms:
            if term == "viscous":
                out.append(dq)
            elif term == "coulomb":
                out.append(np.sign(dq) if self.smoothing == 0 else np.tanh(dq / self.smoothing))
            else:
                out.append(np.ones_like(dq))
        return out


@dataclass(frozen=True)
class Base:
    r"""Base parameters of a problem's columns: :math:`\phi = K x`, :math:`W = W_b K`.

    Attributes:
        independent: Column indices kept, shape (r,), increasing.
        K: Shape (r, p).
        names: One per base parameter (``<name>R`` when others are regrouped into it).
    """

    independent: np.ndarray
    K: np.ndarray
    names: tuple[str, ...]

    @property
    def rank(self) -> int:
        """Number of base parameters r."""
        return int(self.independent.size)

    def terms(self, k: int, names: Sequence[str]) -> dict[str, float]:
        """Parameter name -> coefficient in base parameter ``k``."""
        row = self.K[k]
        return {names[int(i)]: float(row[i]) for i in np.flatnonzero(row)}


class Problem:
    """What is identified for one robot, and the stacked regressor of a processed log.

    Args:
        robot: The :class:`~adaptrack.model.robots.Robot` (the URDF's values are the prior and the
            known part).
        friction: The friction terms.
        bodies: Links whose parameters are unknown (``None``: every body). Ignored with
            ``payload_frame``.
        payload_frame: Identify only a payload rigidly attached to this frame.

    Attributes:
        names: Names of the unknown parameters, shape (p,): ``<link>.<param>`` (or
            ``payload.<param>``) then ``<joint>.<term>``.
        body_slices: Per unknown body (or the payload), its ten entries.
        prior: The URDF's values of the unknowns (payload and friction: zero), shape (p,).
    """

    def __init__(
        self,
        robot,
        friction: Friction = Friction(),
        *,
        bodies: Sequence[str] | None = None,
        payload_frame: str | None = None,
    ):
        self.robot = robot
        self.model = robot.model
        self.nv = int(self.model.nv)
        self.friction = friction
        self.payload_frame = payload_frame
        n_bodies = self.model.njoints - 1
        self.theta_urdf = np.concatenate([self.model.inertias[j].toDynamicParameters() for j in range(1, n_bodies + 1)])
        self.transform = None
        if payload_frame is not None:
            try:
                frame = self.model.frames[robot.frame_id(payload_frame)]
            except NameNotFound as exc:
                raise NameNotFound("frame (--payload-only)", payload_frame, exc.choices) from None
            if frame.parentJoint == 0:
                raise InvalidParameter(f"--payload-only {payload_frame}: the frame does not move (fixed to the base)")
            self.payload_joint = int(frame.parentJoint)
            H = frame.placement.homogeneous
            self.transform = np.column_stack(
                [from_pseudo_inertia(H @ PSEUDO_INERTIA_BASIS[a] @ H.T) for a in range(10)]
            )
            self.unknown_bodies: tuple[int, ...] = (self.payload_joint - 1,)
            inertial_names = [f"payload.{p}" for p in INERTIAL_NAMES]
            self.body_labels = ("payload",)
        else:
            if bodies is None:
                self.unknown_bodies = tuple(range(n_bodies))
            else:
                index = []
                for name in bodies:
                    if name not in robot.body_names:
                        raise NameNotFound("body (--bodies)", name, robot.body_names)
                    index.append(robot.body_names.index(name))
                self.unknown_bodies = tuple(sorted(set(index)))
            self.body_labels = tuple(robot.body_names[b] for b in self.unknown_bodies)
            inertial_names = [f"{robot.body_names[b]}.{p}" for b in self.unknown_bodies for p in INERTIAL_NAMES]
        self.n_inertial = len(inertial_names)
        self.names = tuple(inertial_names) + tuple(
            f"{joint}.{term}" for term in friction.terms for joint in robot.joint_names
        )
        self.body_slices = tuple(slice(10 * i, 10 * i + 10) for i in range(len(self.body_labels)))
        unknown_cols = np.concatenate([np.arange(10 * b, 10 * b + 10) for b in self.unknown_bodies])
        known = self.theta_urdf.copy()
        if payload_frame is None:
            known[unknown_cols] = 0.0
            prior_inertial = self.theta_urdf[unknown_cols]
        else:
            prior_inertial = np.zeros(10)
        self.theta_known = known
        self.prior = np.concatenate([prior_inertial, np.zeros(self.size - self.n_inertial)])
        self._unknown_cols = unknown_cols
        self._data = self.model.createData()

    @property
    def size(self) -> int:
        """Number of unknown parameters p."""
        return len(self.names)

    def friction_slice(self, term: str) -> slice:
        """Entries of one friction term (one per joint)."""
        k = self.friction.terms.index(term)
        start = self.n_inertial + k * self.nv
        return slice(start, start + self.nv)

    def regressor(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The stacked regressor and known torque of N samples.

        Args:
            q, dq, ddq: Shape (N, nv).

        Returns:
            ``(W, tau_known)``: shape (N nv, p) and (N nv,), rows sample-major (row ``k nv + j``
            is joint ``j`` at sample ``k``).
        """
        n, nv = q.shape[0], self.nv
        model, data = self.model, self._data
        Y = np.empty((n, nv, self.theta_urdf.size))
        for k in range(n):  # the floor: one Pinocchio regressor per sample
            Y[k] = pin.computeJointTorqueRegressor(model, data, q[k], dq[k], ddq[k])
        # armature: in RNEA, not in the joint-torque regressor
        known = Y @ self.theta_known + np.asarray(model.armature, float) * ddq
        W = np.zeros((n, nv, self.size))
        if self.transform is None:
            W[:, :, : self.n_inertial] = Y[:, :, self._unknown_cols]
        else:
            W[:, :, :10] = Y[:, :, self._unknown_cols] @ self.transform
        diag = np.arange(nv)
        for t, values in enumerate(self.friction.columns(dq)):
            W[:, diag, self.n_inertial + t * nv + diag] = values
        return W.reshape(n * nv, self.size), known.reshape(n * nv)

    def inertial_to_joint(self, x: np.ndarray) -> np.ndarray:
        """The unknown bodies' ten parameters in joint coordinates, shape (n_unknown_bodies, 10)."""
        inertial = np.asarray(x[: self.n_inertial], float).reshape(-1, 10)
        return inertial if self.transform is None else (self.transform @ inertial[0])[None, :]

    def full_theta(self, x: np.ndarray) -> np.ndarray:
        """Every body's ten parameters (joint coordinates) with the unknowns ``x``, shape (10 n,)."""
        theta = self.theta_known.copy() if self.transform is None else self.theta_urdf.copy()
        parts = self.inertial_to_joint(x)
        for i, b in enumerate(self.unknown_bodies):
            theta[10 * b : 10 * b + 10] += parts[i]
        return theta

    def check_motion(self, path, q: np.ndarray) -> None:
        """Refuse a log in which a joint never moves (its parameters cannot be seen)."""
        still = [j for j, name in enumerate(self.robot.joint_names) if np.ptp(q[:, j]) <= STILL_RANGE]
        if still:
            names = ", ".join(self.robot.joint_names[j] for j in still)
            raise LogError(
                f"{path}: not excited: joint(s) {names} never move (range of q <= {STILL_RANGE:g}); "
                f"excite every joint (e.g. a Fourier trajectory)"
            )


def structural_base(
    problem: Problem, *, seed: int = 0, samples: int | None = None, tolerance: float = RANK_TOLERANCE
) -> Base:
    """The base parameters of a problem's columns, from random states (independent of any log).

    Raises:
        InvalidParameter: The regrouping does not reproduce the columns (increase ``samples``).
    """
    model = problem.model
    count = samples if samples is not None else max(60, int(np.ceil(4 * problem.size / problem.nv)))
    q, dq, ddq = random_states(model, count, np.random.default_rng(seed))
    W, _ = problem.regressor(q, dq, ddq)
    independent, beta, alive = _qr_columns(W, tolerance)
    p = problem.size
    dependent = np.setdiff1d(np.arange(p), independent)
    Wb = W[:, independent]
    nb = np.linalg.norm(Wb, axis=0)[:, None]
    nd = np.maximum(np.linalg.norm(W[:, dependent], axis=0)[None, :], 1e-300)
    beta[np.abs(beta) * nb <= COEFFICIENT_TOLERANCE * nd] = 0.0
    beta[:, ~alive[dependent]] = 0.0
    scale = float(np.max(np.linalg.norm(W, axis=0)))
    residual = np.linalg.norm(Wb @ beta - W[:, dependent]) if dependent.size else 0.0
    if residual > 1e-6 * scale * np.sqrt(W.shape[0]):
        raise InvalidParameter(f"base parameters: regrouping residual {residual:.3g} too large; increase samples")
    K = np.zeros((independent.size, p))
    K[np.arange(independent.size), independent] = 1.0
    K[:, dependent] = beta
    names = tuple(
        f"{problem.names[i]}R" if np.count_nonzero(K[k]) > 1 else problem.names[i] for k, i in enumerate(independent)
    )
    return Base(independent, K, names)


def _qr_columns(W: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Independent columns of W (column-normalised QR, no pivoting) and W_d = W_b beta."""
    norms = np.linalg.norm(W, axis=0)
    scale = float(np.max(norms)) if norms.size else 0.0
    if scale == 0.0:
        raise InvalidParameter("the regressor is identically zero: nothing is identifiable")
    alive = norms > 1e-12 * scale
    Wn = np.zeros_like(W)
    Wn[:, alive] = W[:, alive] / norms[alive]
    R = cast(np.ndarray, np.linalg.qr(Wn, mode="r"))  # mode="r" returns R alone
    diag = np.zeros(W.shape[1])
    m = min(R.shape)
    diag[:m] = np.abs(np.diag(R))[:m]
    independent = np.flatnonzero(alive & (diag > tolerance))
    dependent = np.setdiff1d(np.arange(W.shape[1]), independent)
    beta = (
        np.linalg.lstsq(W[:, independent], W[:, dependent], rcond=None)[0]
        if dependent.size
        else np.zeros((independent.size, 0))
    )
    return independent, beta, alive


def pseudo_inertias(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Pseudo-inertia of each unknown body (the payload: in its frame), shape (b, 4, 4)."""
    return pseudo_inertia(np.asarray(x[: problem.n_inertial], float).reshape(-1, 10))
