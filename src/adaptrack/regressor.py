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

    def __init__(self, model: pin.Model):
        self.model = model
        self.data = model.createData()
        self.nv = int(model.nv)
        self.n_inertial = 10 * (model.njoints - 1)
        self._regressor = np.zeros((self.nv, self.n_inertial + self.nv))
        self._v1 = np.zeros(self.nv)
        self._v2 = np.zeros(self.nv)
        # Views reused by every call (no per-call slicing), and scratch vectors.
        n, cols = self.n_inertial, self.n_inertial + self.nv
        self._inertial = self._regressor[:, :n]
        self._viscous = self._regressor[:, n:]
        self._viscous_diagonal = self._regressor.reshape(-1)[n :: cols + 1][: self.nv]
        self._tau = np.zeros(self.nv)
        self._damping = model.damping  # a live view of the model's vector (follows later edits)
        self._lower = np.tril_indices(self.nv, -1)
        self._scratch = np.zeros(self.nv)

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
        # Viscous friction columns use the measured velocity, as the lesson does.
        self._viscous[...] = 0.0
        self._viscous_diagonal[...] = dq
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
        return np.hstack([y, np.diag(v)])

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
        return tau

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

        .. math:: \ddot q = M^{-1}(\tau - B\dot q - C\dot q - g)

        Pinocchio's ABA does not apply ``model.damping``; this does.
        """
        effective = np.multiply(self._damping, dq, out=self._tau)
        np.subtract(tau, effective, out=effective)
        ddq = pin.aba(self.model, self.data, q, dq, effective)  # the binding returns a copy
        if out is None:
            return ddq
        out[...] = ddq
        return out
