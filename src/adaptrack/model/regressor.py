r"""The thin layer over Pinocchio: dynamics terms and the Slotine–Li regressor.

Everything that calls Pinocchio's dynamics algorithms lives here, so that controllers read
like the equations. All functions work on preallocated buffers owned by a :class:`Dynamics`.

The Slotine–Li regressor satisfies

.. math:: Y(q,\dot q,\dot q_r,\ddot q_r)\,\theta = M(q)\ddot q_r + C(q,\dot q)\dot q_r + g(q) + B\dot q

with :math:`C` the Christoffel-symbol matrix (:math:`\dot M - 2C` skew-symmetric). Pinocchio's
standard regressor gives :math:`Y_s(q,v,a)\theta = Ma + C(q,v)v + g`, whose velocity part is the
quadratic form :math:`Q(v) = C(q,v)v`. Because the Christoffel bilinear form
:math:`\Gamma(v,w) = C(q,v)w` is symmetric, polarization gives the mixed term from two
evaluations:

.. math:: 2\,Y_s\!\left(q, \tfrac{\dot q + \dot q_r/4}{\sqrt 2}, \ddot q_r\right)
          - Y_s\!\left(q, \dot q - \tfrac{\dot q_r}{4}, \ddot q_r\right)
          = Y(q,\dot q,\dot q_r,\ddot q_r)\ \text{(inertial part)},

since :math:`Q(\dot q + w/4) - Q(\dot q - w/4) = \Gamma(\dot q, w)` and the acceleration and
gravity terms enter with weights :math:`2 - 1 = 1`. The same identity with RNEA evaluates
:math:`M\ddot q_r + C(q,\dot q)\dot q_r + g` for a fixed model at the cost of two RNEA passes.

Feeding :math:`(\dot q_r, \ddot q_r)` straight into :math:`Y_s` gives :math:`C(q,\dot q_r)\dot q_r`
instead: wrong for two or more joints (exact for one), see :func:`standard_regressor`.

Per-joint columns follow the inertial ones, in the order of
:class:`~adaptrack.model.parameters.ParameterSpace`: viscous :math:`\dot q` (always), then optionally
Coulomb :math:`\tanh(\dot q/\varepsilon)` (measured velocity, like the viscous column) and
armature :math:`\ddot q_r` (:meth:`Dynamics.for_space` picks them from the space).

The plant side (:meth:`Dynamics.forward_dynamics`) applies what ABA does not: viscous
``model.damping`` and Coulomb ``model.friction`` as :math:`f_c\tanh(\dot q/\varepsilon_p)`.
ABA, CRBA and RNEA include ``model.armature`` themselves (Pinocchio 3+); the joint-torque
regressor does not, hence the optional armature column.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

__all__ = ["Dynamics"]

_INV_SQRT2 = 1.0 / math.sqrt(2.0)


class Dynamics:
    """Dynamics terms of one Pinocchio model, evaluated into reused buffers.

    Args:
        model: The Pinocchio model (controller's nominal model or the plant's true model).

    Attributes:
        nv: Degrees of freedom.
        n_inertial: Number of inertial parameters (10 per body).
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        coulomb_epsilon: float | None = None,
        armature: bool = False,
        friction_epsilon: float | None = None,
    ):
        r"""Dynamics terms of ``model``, with the optional Coulomb and armature columns.

        Args:
            model: The Pinocchio model.
            coulomb_epsilon: Add the Coulomb columns :math:`\tanh(\dot q/\varepsilon)` with
                this :math:`\varepsilon` [rad/s] to the regressors (default: none).
            armature: Add the armature columns (:math:`\ddot q_r`) to the regressors.
            friction_epsilon: :math:`\varepsilon_p` [rad/s] of the Coulomb friction
                ``model.friction`` applied by :meth:`forward_dynamics` (and
                :meth:`reference_torque`). ``None`` (default): Coulomb friction is not applied
                (the URDF's ``<dynamics friction>`` is ignored, as before); it is applied only
                when this is given and ``model.friction`` is non-zero at construction.
        """
        self.model = model
        self.data = model.createData()
        self.nv = int(model.nv)
        self.n_inertial = 10 * (model.njoints - 1)
        self.coulomb_epsilon = None if coulomb_epsilon is None else float(coulomb_epsilon)
        self.armature_columns = bool(armature)
        blocks = 1 + (self.coulomb_epsilon is not None) + self.armature_columns
        self._regressor = np.zeros((self.nv, self.n_inertial + blocks * self.nv))
        self._v1 = np.zeros(self.nv)
        self._v2 = np.zeros(self.nv)
        # Views reused by every call (no per-call slicing), and scratch vectors.
        n, cols = self.n_inertial, self.n_inertial + blocks * self.nv
        self._inertial = self._regressor[:, :n]
        self._viscous = self._regressor[:, n:]  # every per-joint block (only diagonals are set)
        flat = self._regressor.reshape(-1)
        self._viscous_diagonal = flat[n :: cols + 1][: self.nv]
        start = n + self.nv
        self._coulomb_diagonal = self._armature_diagonal = None
        if self.coulomb_epsilon is not None:
            self._coulomb_diagonal = flat[start :: cols + 1][: self.nv]
            self._inv_eps = 1.0 / self.coulomb_epsilon
            start += self.nv
        if self.armature_columns:
            self._armature_diagonal = flat[start :: cols + 1][: self.nv]
        self._tau = np.zeros(self.nv)
        self._damping = model.damping  # a live view of the model's vector (follows later edits)
        self._friction = model.friction
        self._has_friction = friction_epsilon is not None and bool(np.any(np.asarray(model.friction) != 0.0))
        self._inv_eps_p = 1.0 / float(1.0 if friction_epsilon is None else friction_epsilon)
        self._lower = np.tril_indices(self.nv, -1)
        self._scratch = np.zeros(self.nv)
        self._scratch2 = np.zeros(self.nv)

    @classmethod
    def for_space(cls, model: pin.Model, space, **kwargs) -> Dynamics:
        """Dynamics whose regressor columns match :class:`~adaptrack.model.parameters.ParameterSpace` ``space``."""
        return cls(
            model,
            coulomb_epsilon=space.coulomb_epsilon if space.coulomb else None,
            armature=space.armature,
            **kwargs,
        )

    @property
    def damping(self) -> np.ndarray:
        """Joint viscous friction B [N m s/rad] applied by :meth:`forward_dynamics`, shape (nv,) (a copy)."""
        return np.asarray(self._damping, float).copy()

    @property
    def coulomb(self) -> np.ndarray | None:
        """Coulomb friction f_c [N m] applied by :meth:`forward_dynamics`, shape (nv,), or ``None`` (none)."""
        return np.asarray(self._friction, float).copy() if self._has_friction else None

    @property
    def coulomb_smoothing(self) -> float:
        r""":math:`\varepsilon_p` [rad/s] of the smoothed Coulomb term :math:`f_c\tanh(\dot q/\varepsilon_p)`."""
        return 1.0 / self._inv_eps_p

    @property
    def n_columns(self) -> int:
        """Number of regressor columns."""
        return self._regressor.shape[1]

    def _joint_columns(self, dq, acc) -> None:
        """Fill the per-joint blocks: viscous q', Coulomb tanh(q'/eps), armature (acceleration)."""
        self._viscous[...] = 0.0
        self._viscous_diagonal[...] = dq
        if self._coulomb_diagonal is not None:
            np.tanh(np.multiply(dq, self._inv_eps, out=self._scratch2), out=self._coulomb_diagonal)
        if self._armature_diagonal is not None:
            self._armature_diagonal[...] = acc

    # -- regressors -----------------------------------------------------------------------------

    def slotine_li_regressor(self, q, dq, dq_r, ddq_r) -> np.ndarray:
        r"""Full Slotine–Li regressor, inertial and viscous columns, shape (nv, 10 n + nv).

        The returned array is an internal buffer, overwritten by the next call.

        Args:
            q: Joint positions, shape (nv,).
            dq: Measured joint velocities, shape (nv,).
            dq_r: Reference velocity :math:`\dot q_r`, shape (nv,).
            ddq_r: Reference acceleration :math:`\ddot q_r`, shape (nv,).
        """
        v1, v2 = self._polarized_velocities(dq, dq_r)
        inertial = self._inertial
        # The binding returns a copy of data.jointTorqueRegressor (one allocation per call).
        y1 = pin.computeJointTorqueRegressor(self.model, self.data, q, v1, ddq_r)
        np.multiply(y1, 2.0, out=inertial)
        inertial -= pin.computeJointTorqueRegressor(self.model, self.data, q, v2, ddq_r)
        # Viscous (and Coulomb) friction columns use the measured velocity, as the lesson does.
        self._joint_columns(dq, ddq_r)
        return self._regressor

    def _polarized_velocities(self, dq, dq_r) -> tuple[np.ndarray, np.ndarray]:
        r""":math:`v_1 = (\dot q + \dot q_r/4)/\sqrt 2`, :math:`v_2 = \dot q - \dot q_r/4` (buffers)."""
        v1, v2 = self._v1, self._v2
        np.multiply(dq_r, 0.25, out=v2)
        np.add(dq, v2, out=v1)
        v1 *= _INV_SQRT2
        np.subtract(dq, v2, out=v2)
        return v1, v2

    def standard_regressor(self, q, v, a) -> np.ndarray:
        r"""Pinocchio's standard regressor with viscous columns: :math:`Ma + C(q,v)v + g + Bv`.

        Fed with :math:`(\dot q_r, \ddot q_r)` this is *not* the Slotine–Li regressor; it is
        kept for tests and teaching. Returns a new array.
        """
        y = np.reshape(pin.computeJointTorqueRegressor(self.model, self.data, q, v, a), (self.nv, self.n_inertial))
        blocks = [y, np.diag(v)]
        if self.coulomb_epsilon is not None:
            blocks.append(np.diag(np.tanh(np.asarray(v, float) / self.coulomb_epsilon)))
        if self.armature_columns:
            blocks.append(np.diag(a))
        return np.hstack(blocks)

    # -- model terms ----------------------------------------------------------------------------

    def reference_torque(self, q, dq, dq_r, ddq_r, out: np.ndarray | None = None) -> np.ndarray:
        r""":math:`M\ddot q_r + C(q,\dot q)\dot q_r + g + B\dot q` for this model (two RNEA passes).

        Returns a new array unless ``out`` is given.
        """
        v1, v2 = self._polarized_velocities(dq, dq_r)
        tau = np.empty(self.nv) if out is None else out
        np.multiply(pin.rnea(self.model, self.data, q, v1, ddq_r), 2.0, out=tau)
        tau -= pin.rnea(self.model, self.data, q, v2, ddq_r)
        tau += np.multiply(self._damping, dq, out=self._scratch)
        if self._has_friction:
            tau += self.coulomb_torque(dq, out=self._scratch)
        return tau

    def add_joint_friction(self, dq, tau: np.ndarray, scratch: np.ndarray) -> np.ndarray:
        r"""``tau += B q̇ (+ f_c tanh(q̇/ε_p))``: the model's joint friction added in place.

        Args:
            dq: Joint velocities [rad/s], shape (nv,).
            tau: Torque to add to [N m], shape (nv,) (modified).
            scratch: Work buffer, shape (nv,).
        """
        tau += np.multiply(self._damping, dq, out=scratch)
        if self._has_friction:
            tau += self.coulomb_torque(dq, out=scratch)
        return tau

    def coulomb_torque(self, dq, out: np.ndarray | None = None) -> np.ndarray:
        r"""The model's Coulomb friction :math:`f_c\tanh(\dot q/\varepsilon_p)` (``model.friction``)."""
        out = np.empty(self.nv) if out is None else out
        np.multiply(dq, self._inv_eps_p, out=out)
        np.tanh(out, out=out)
        out *= self._friction
        return out

    def mass_matrix(self, q) -> np.ndarray:
        """Symmetric joint-space inertia matrix M(q), shape (nv, nv); a new array."""
        pin.crba(self.model, self.data, q)
        upper = self.data.M
        mass = upper.copy()
        mass[self._lower] = mass.T[self._lower]  # crba fills the upper triangle only
        return mass

    def coriolis_matrix(self, q, dq) -> np.ndarray:
        r"""Pinocchio's :math:`C(q,\dot q)` (the one with :math:`\dot M - 2C` skew), a new array."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, dq).copy()

    def gravity(self, q) -> np.ndarray:
        """Generalized gravity g(q), shape (nv,); a new array."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def forward_dynamics(self, q, dq, tau, out: np.ndarray | None = None) -> np.ndarray:
        r"""Joint accelerations of the plant: ABA with joint viscous friction applied.

        .. math:: \ddot q = M^{-1}(\tau - B\dot q - f_c\tanh(\dot q/\varepsilon_p) - C\dot q - g)

        Pinocchio's ABA does not apply ``model.damping`` or ``model.friction``; this does
        (``model.armature`` is inside ABA's M).
        """
        effective = np.multiply(self._damping, dq, out=self._tau)
        if self._has_friction:  # Coulomb friction model.friction (smoothed), unknown to ABA
            effective += self.coulomb_torque(dq, out=self._scratch2)
        np.subtract(tau, effective, out=effective)
        ddq = pin.aba(self.model, self.data, q, dq, effective)  # the binding returns a copy
        if out is None:
            return ddq
        out[...] = ddq
        return out


class BodyRegressor:
    r"""The Slotine–Li terms when only whole bodies are adapted (payload-only), computed cheaply.

    For adapted bodies :math:`j` the regressor columns are
    :math:`J_j^T\,(2A_1 - A_2)`, with :math:`A_i` Pinocchio's ``jointBodyRegressor`` (local
    frame) after the two polarized RNEA passes and :math:`J_j` the local joint Jacobian; the
    known part :math:`Y\theta_k` is those same two RNEA passes (:math:`2\tau_1 - \tau_2`) on a
    copy of the model carrying the *known* inertias (the adapted bodies' zeroed), plus the known
    viscous torque. Equal to :meth:`Dynamics.slotine_li_regressor` at rounding level, at a third
    of its cost (no full 10 n-column regressor is formed).

    Args:
        model: The controller's nominal model (structure).
        bodies: Adapted bodies, 0-based joint order; the adapted columns are their ten
            parameters each, in this order.
        known: The held full parameter vector :math:`\theta_k` (adapted entries zero), in the
            layout of a space without Coulomb / armature blocks.
    """

    def __init__(self, model: pin.Model, bodies, known: np.ndarray):
        nv = int(model.nv)
        n_inertial = 10 * (model.njoints - 1)
        known = np.asarray(known, dtype=float)
        if known.shape != (n_inertial + nv,):
            raise ValueError("BodyRegressor needs a space with inertial and viscous blocks only")
        self.model = pin.Model(model)
        for b in range(model.njoints - 1):
            values = known[10 * b : 10 * b + 10]
            if values[0] == 0.0 and np.any(values != 0.0):
                raise ValueError("a massless body with a first moment or inertia is not a Pinocchio inertia")
            # (FromDynamicParameters divides by the mass: a zeroed body must be Inertia.Zero.)
            inertia = pin.Inertia.Zero() if values[0] == 0.0 else pin.Inertia.FromDynamicParameters(values)
            self.model.inertias[b + 1] = inertia
        self.model.armature[:] = 0.0  # the joint-torque regressor has no armature either
        self.data = self.model.createData()
        self.joints = tuple(int(b) + 1 for b in bodies)
        self.viscous = known[n_inertial:].copy()
        self.regressor = np.empty((nv, 10 * len(self.joints)))
        self.known_tau = np.empty(nv)
        self._blocks = [self.regressor[:, 10 * i : 10 * i + 10] for i in range(len(self.joints))]
        self._a = np.empty((6, 10))
        self._scratch = np.empty(nv)
        self._v1 = np.empty(nv)
        self._v2 = np.empty(nv)

    @classmethod
    def for_parameterization(cls, model: pin.Model, param) -> BodyRegressor | None:
        """The fast path for ``param`` if it adapts whole bodies only (at most 3), else ``None``."""
        space = param.space
        if param.columns is None or space.coulomb or space.armature or param.kind == "base":
            return None
        columns = np.asarray(param.columns)
        if columns.size == 0 or columns.size % 10 or columns.size > 30:
            return None
        bodies = []
        for i in range(0, columns.size, 10):
            start = int(columns[i])
            if (
                start % 10
                or start >= space.n_inertial
                or not np.array_equal(columns[i : i + 10], np.arange(start, start + 10))
            ):
                return None
            bodies.append(start // 10)
        if not np.all(param.known[columns] == 0.0):
            return None
        try:
            return cls(model, bodies, param.known)
        except ValueError:
            return None

    def evaluate(self, q, dq, dq_r, ddq_r) -> tuple[np.ndarray, np.ndarray]:
        r"""Adapted columns :math:`YP` (nv, 10 k) and :math:`Y\theta_k` (nv,), internal buffers."""
        model, data, a, joints = self.model, self.data, self._a, self.joints
        v1, v2 = self._v1, self._v2
        np.multiply(dq_r, 0.25, out=v2)
        np.add(dq, v2, out=v1)
        v1 *= _INV_SQRT2
        np.subtract(dq, v2, out=v2)
        tau = self.known_tau
        np.multiply(pin.rnea(model, data, q, v1, ddq_r), 2.0, out=tau)
        if len(joints) == 1:
            np.multiply(pin.jointBodyRegressor(model, data, joints[0]), 2.0, out=a)
            tau -= pin.rnea(model, data, q, v2, ddq_r)
            a -= pin.jointBodyRegressor(model, data, joints[0])
            np.matmul(pin.computeJointJacobian(model, data, q, joints[0]).T, a, out=self.regressor)
        else:
            firsts = [2.0 * pin.jointBodyRegressor(model, data, j) for j in joints]
            tau -= pin.rnea(model, data, q, v2, ddq_r)
            for j, first, block in zip(joints, firsts, self._blocks):
                first -= pin.jointBodyRegressor(model, data, j)
                np.matmul(pin.computeJointJacobian(model, data, q, j).T, first, out=block)
        tau += np.multiply(self.viscous, dq, out=self._scratch)
        return self.regressor, tau
