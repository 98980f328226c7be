r"""Exact regressors of the generalized-momentum form of the dynamics (no acceleration needed).

With :math:`p = M(q)\dot q` and :math:`\dot M = C + C^T` (Christoffel :math:`C`),

.. math:: \tau = \dot p - C^T(q,\dot q)\dot q + g(q) + B\dot q,
          \qquad C^T\dot q = \partial T/\partial q,\quad T = \tfrac12\dot q^T M\dot q .

Every term is linear in the inertial parameters. Per body :math:`i` with body-frame velocity
:math:`v_i = J_i\dot q` (:math:`J_i` the body Jacobian, Pinocchio's ``LOCAL`` frame) and spatial
inertia :math:`I_i(\theta_i)` (constant in that frame):

.. math:: (M\dot q)_k = \sum_i J_{i,k}^T I_i v_i,\qquad
          g_k = \sum_i J_{i,k}^T I_i a_{g,i},\qquad
          (C^T\dot q)_k = \sum_i \Big(\frac{\partial v_i}{\partial q_k}\Big)^T I_i v_i,
          \quad \frac{\partial v_i}{\partial q_k} = \dot J_{i,k} + v_i \times J_{i,k},

with :math:`a_{g,i} = -{}^iR_0\,g` the gravity "acceleration" of RNEA in body axes. (The last
identity: in world axes :math:`\partial v^0_i/\partial q_k = J^0_k \times (v^0_i - v^0_k)` for
:math:`k` on the path to :math:`i`, and :math:`{}^iX_0` depends on :math:`q_k` through
:math:`-J^0_k\times`; together :math:`{}^iX_0(v^0_k \times J^0_k)`, which equals
:math:`\dot J_{i,k} + v_i\times J_{i,k}` in body axes.) A pairing :math:`a^T I(\theta) v` of a
motion :math:`a` with the momentum of a motion :math:`v = [\nu; \omega]` is linear in
:math:`\theta = [m, h, I_{xx}, I_{xy}, I_{yy}, I_{xz}, I_{yz}, I_{zz}]` (inertia about the frame
origin):

.. math:: a^T I v = m\,a_\nu\!\cdot\nu + h\cdot(a_\nu\times\omega + \nu\times a_\omega)
          + a_\omega^T I\,\omega .

So all three regressors are *exact* (rounding only) from one forward pass of Pinocchio's
kinematics (``computeJointJacobiansTimeVariation``). Checked against ``crba``,
``computeGeneralizedGravity`` and ``computeCoriolisMatrix`` in ``tests/control/test_adaptation_laws.py``.
Needs 1-DOF joints (revolute / prismatic), which every arm of the toolkit has after locking.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from adaptrack.errors import InvalidParameter

__all__ = ["MomentumRegressors", "pairing_rows"]


def _pairing_tensor() -> np.ndarray:
    r"""Constant T, (6, 6, 10), with :math:`a^T I(\theta) v = a^T(\sum_l v_l T_l)\,\theta`."""
    T = np.zeros((6, 6, 10))
    for j in range(6):
        nu, w = np.eye(6)[j, :3], np.eye(6)[j, 3:]
        for i in range(6):
            a_l, a_w = np.eye(6)[i, :3], np.eye(6)[i, 3:]
            h = np.cross(a_l, w) + np.cross(nu, a_w)
            ax, ay, az = a_w
            wx, wy, wz = w
            T[j, i] = [
                a_l @ nu,
                *h,
                ax * wx,
                ax * wy + ay * wx,
                ay * wy,
                ax * wz + az * wx,
                ay * wz + az * wy,
                az * wz,
            ]
    return T


#: ``_PAIRING[l]`` (6, 10): the regressor of :math:`I(\theta)v` for :math:`v = e_l`, so that
#: :math:`a^T I v = a^T (\sum_l v_l\,\text{\_PAIRING}_l)\,\theta`.
_PAIRING = _pairing_tensor().reshape(6, 60)
#: Motion cross-product matrix as a linear map of v: ``(v @ _CROSS).reshape(6, 6) = v×``.
_CROSS = np.zeros((6, 36))
for _l in range(6):
    _v = np.eye(6)[_l]
    _X = np.zeros((6, 6))
    _wx = np.array([[0, -_v[5], _v[4]], [_v[5], 0, -_v[3]], [-_v[4], _v[3], 0]])
    _X[:3, :3] = _X[3:, 3:] = _wx
    _X[:3, 3:] = np.array([[0, -_v[2], _v[1]], [_v[2], 0, -_v[0]], [-_v[1], _v[0], 0]])
    _CROSS[_l] = _X.reshape(-1)


def pairing_rows(A: np.ndarray, v: np.ndarray) -> np.ndarray:
    r"""Rows of :math:`a^T I(\theta) v` for a stack of motions ``A``.

    .. math:: a^T I v = m\,a_\nu\!\cdot\nu + h\cdot(a_\nu\times\omega + \nu\times a_\omega)
              + a_\omega^T I\,\omega

    Args:
        A: Motions :math:`a`, shape (n, 6, k) ([linear; angular], k motions per body).
        v: Motions :math:`v`, shape (n, 6).

    Returns:
        Shape (n, k, 10): row ``[b, j]`` times :math:`\theta_b` is :math:`a_{bj}^T I_b v_b`.

    """
    R = (v @ _PAIRING).reshape(-1, 6, 10)  # regressor of I v per body
    return np.matmul(np.swapaxes(A, 1, 2), R)


def _motion_cross(v: np.ndarray) -> np.ndarray:
    """Spatial motion cross-product matrices ``v×`` (Pinocchio's [linear; angular]), (n, 6, 6)."""
    return (v @ _CROSS).reshape(-1, 6, 6)


class MomentumRegressors:
    r""":math:`Y_p`, :math:`Y_{C^T}`, :math:`Y_g` of one model at (q, q̇), into reused buffers.

    ``Y_p θ = M(q) q̇``, ``Y_ct θ = C(q,q̇)ᵀ q̇``, ``Y_g θ = g(q)``, each shape (nv, 10 n) over the
    inertial parameters only (friction columns are the caller's).

    Args:
        model: Pinocchio model with 1-DOF joints only.

    """

    def __init__(self, model: pin.Model):
        self.model = model
        self.data = model.createData()
        self.nv = int(model.nv)
        self.n_bodies = model.njoints - 1
        if self.nv != self.n_bodies or any(model.joints[i].nv != 1 for i in range(1, model.njoints)):
            raise InvalidParameter("momentum regressors need 1-DOF joints only (revolute or prismatic)")
        self._gravity = np.concatenate([-np.asarray(model.gravity.linear), np.zeros(3)])
        #: The gravity "acceleration" of RNEA in world axes, [-g; 0], shape (6,).
        self.gravity_motion = self._gravity
        n, nv = self.n_bodies, self.nv
        self._J = np.zeros((n, 6, nv))
        self._dJ = np.zeros((n, 6, nv))
        self._v = np.zeros((n, 6))
        self._ag = np.zeros((n, 6))
        self._A = np.zeros((3 * n, 6, nv))
        self._V = np.zeros((3 * n, 6))
        self.Y_p = np.zeros((nv, 10 * n))
        self.Y_ct = np.zeros((nv, 10 * n))
        self.Y_g = np.zeros((nv, 10 * n))

    def compute(self, q, dq) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fill and return ``(Y_p, Y_ct, Y_g)`` (internal buffers, overwritten by the next call)."""
        model, data = self.model, self.data
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)  # also forward kinematics (q, v)
        local = pin.ReferenceFrame.LOCAL
        J, dJ, v, ag = self._J, self._dJ, self._v, self._ag
        nv = self.nv
        for b in range(self.n_bodies):
            joint = b + 1
            # (.reshape: for one joint the bindings return the 6 x 1 matrices as 1-D arrays)
            J[b] = pin.getJointJacobian(model, data, joint, local).reshape(6, nv)
            dJ[b] = pin.getJointJacobianTimeVariation(model, data, joint, local).reshape(6, nv)
            v[b] = data.v[joint].vector
            ag[b, :3] = data.oMi[joint].rotation.T @ self._gravity[:3]
        n = self.n_bodies
        A = self._A  # [J; dv/dq; J] paired with [v; v; a_g], one vectorized pass
        A[:n] = J
        np.matmul(_motion_cross(v), J, out=A[n : 2 * n])
        A[n : 2 * n] += dJ  # d v_b / d q_k
        A[2 * n :] = J
        V = self._V
        V[:n] = v
        V[n : 2 * n] = v
        V[2 * n :] = ag
        rows = pairing_rows(A, V)  # (3n, nv, 10); rows[b, k] -> Y[k, 10 b : 10 b + 10]
        self.Y_p[...] = np.transpose(rows[:n], (1, 0, 2)).reshape(nv, 10 * n)
        self.Y_ct[...] = np.transpose(rows[n : 2 * n], (1, 0, 2)).reshape(nv, 10 * n)
        self.Y_g[...] = np.transpose(rows[2 * n :], (1, 0, 2)).reshape(nv, 10 * n)
        return self.Y_p, self.Y_ct, self.Y_g
