r"""The Numba kernels of the composite law (:class:`~adaptrack.control.laws.Composite`) in the general loop.

Per RK4 stage, after Pinocchio's ``computeJointJacobiansTimeVariation`` at the measurement,
:func:`momentum_regressors` turns the joint Jacobians and their time variation (world axes)
and the bodies' placements into the generalized-momentum regressors
(:mod:`adaptrack.control.laws.momentum`):
:math:`Y_p\theta = M\dot q`, :math:`Y_b\theta = g - C^T\dot q` (+ the viscous column), each row
a pairing :math:`a^TI(\theta)v` of a motion with a momentum,

.. math:: a^T I v = m\,a_\nu\!\cdot\nu + h\cdot(a_\nu\times\omega + \nu\times a_\omega)
          + a_\omega^T I\,\omega ,

with :math:`a = J_{b,k}` (momentum), :math:`\dot J_{b,k} + v_b\times J_{b,k}` paired with
:math:`v_b` (:math:`C^T\dot q`) and :math:`J_{b,k}` paired with the gravity motion
:math:`[R_b^T(-g);\,0]`, all in body axes. :func:`composite_rate` is then the law (filters, prediction error,
:math:`\dot{\hat\phi} = -P(Y^Ts + W^TR\varepsilon)`, the Riccati equation of :math:`P` with
bounded-gain forgetting) on the law workspace ``lw`` (:class:`~adaptrack.engines.compiled_layout.LawLayout`);
plain loops, no ``np.linalg``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from adaptrack.engines.compiled_layout import (
    H_F,
    H_NIN,
    H_NV,
    H_P,
    L_CSEL,
    L_FORGET,
    L_KBOUND,
    L_LF,
    O_DQ,
    Q_BAUG,
    Q_CSEL,
    Q_EPS,
    Q_G,
    Q_GRAV,
    Q_M,
    Q_PSYM,
    Q_PW,
    Q_R,
    Q_SL,
    Q_SUP,
    Q_TLAW,
    Q_W,
    Q_YBA,
    Q_YBM,
    Q_YP,
    Q_YPA,
    Q_YPM,
)

njit = numba.njit(cache=True, nogil=True)


@njit
def _pairing(a, v, out, offset):
    r"""The ten coefficients of :math:`a^T I(\theta) v` (θ in Pinocchio's order) into ``out[offset:]``."""
    out[offset] = a[0] * v[0] + a[1] * v[1] + a[2] * v[2]
    out[offset + 1] = (a[1] * v[5] - a[2] * v[4]) + (v[1] * a[5] - v[2] * a[4])
    out[offset + 2] = (a[2] * v[3] - a[0] * v[5]) + (v[2] * a[3] - v[0] * a[5])
    out[offset + 3] = (a[0] * v[4] - a[1] * v[3]) + (v[0] * a[4] - v[1] * a[3])
    out[offset + 4] = a[3] * v[3]
    out[offset + 5] = a[3] * v[4] + a[4] * v[3]
    out[offset + 6] = a[4] * v[4]
    out[offset + 7] = a[3] * v[5] + a[5] * v[3]
    out[offset + 8] = a[4] * v[5] + a[5] * v[4]
    out[offset + 9] = a[5] * v[5]


@njit
def _act_inv(h, motion, out, offset):
    """The motion ``motion`` (world axes, at the world origin) in the frame of placement ``h`` (4 x 4)."""
    # linear: R^T (nu - p x w); angular: R^T w
    d0 = motion[0] - (h[1, 3] * motion[5] - h[2, 3] * motion[4])
    d1 = motion[1] - (h[2, 3] * motion[3] - h[0, 3] * motion[5])
    d2 = motion[2] - (h[0, 3] * motion[4] - h[1, 3] * motion[3])
    for i in range(3):
        out[offset + i] = h[0, i] * d0 + h[1, i] * d1 + h[2, i] * d2
        out[offset + 3 + i] = h[0, i] * motion[3] + h[1, i] * motion[4] + h[2, i] * motion[5]


@njit
def momentum_regressors(ws, lw, jac, djac, placements):
    r"""Every body's columns of :math:`Y_p` and :math:`Y_b = Y_g - Y_{C^T}` (momentum regressors).

    ``jac``, ``djac``: Pinocchio's ``data.J``, ``data.dJ`` (world axes) after
    ``computeJointJacobiansTimeVariation``; ``placements``: each body's ``oMi`` as a 4 x 4
    matrix. In body axes :math:`J_{b,k} = X_b^{-1}J^0_k` and
    :math:`\dot J_{b,k} + v_b	imes J_{b,k} = X_b^{-1}\dot J^0_k` (:math:`\dot X_b^{-1} = -v_b	imes X_b^{-1}`),
    on the joints that support the body (``Q_SUP``), zero on the others.
    """
    n, nin, dqm = int(ws[H_NV]), int(ws[H_NIN]), int(ws[O_DQ])
    ypm, ybm, grav, sup, scratch = int(lw[Q_YPM]), int(lw[Q_YBM]), int(lw[Q_GRAV]), int(lw[Q_SUP]), int(lw[Q_M])
    a = lw[scratch : scratch + 6]
    a_ct = lw[scratch + 6 : scratch + 12]
    v = lw[scratch + 12 : scratch + 18]
    a_g = lw[scratch + 18 : scratch + 24]
    row = lw[scratch + 24 : scratch + 34]
    world = lw[scratch + 34 : scratch + 40]
    for body in range(len(placements)):
        h = placements[body]
        for r in range(6):  # the body's velocity: X^-1 (sum of its supporting joints' J^0_k dq_k)
            acc = 0.0
            for k in range(n):
                if lw[sup + body * n + k] != 0.0:
                    acc += jac[r, k] * ws[dqm + k]
            world[r] = acc
        _act_inv(h, world, v, 0)
        for i in range(3):  # gravity motion in body axes: R^T (-g)
            acc = 0.0
            for j in range(3):
                acc += h[j, i] * lw[grav + j]
            a_g[i] = acc
            a_g[3 + i] = 0.0
        column = 10 * body
        for k in range(n):
            base = k * nin + column
            if lw[sup + body * n + k] == 0.0:
                for c in range(10):
                    lw[ypm + base + c] = 0.0
                    lw[ybm + base + c] = 0.0
                continue
            _act_inv(h, jac[:, k], a, 0)
            _act_inv(h, djac[:, k], a_ct, 0)
            _pairing(a, v, lw, ypm + base)
            _pairing(a, a_g, lw, ybm + base)
            _pairing(a_ct, v, row, 0)
            for c in range(10):
                lw[ybm + base + c] -= row[c]


@njit
def composite_gain_times(ws, lw, state, vector, out):
    """:math:`P v` with the symmetrized :math:`P` of the controller ``state`` (estimates, filters, P)."""
    n, p = int(ws[H_NV]), int(ws[H_P])
    gain = p + 2 * n * (p + 1) + n
    for a in range(p):
        acc = 0.0
        for b in range(p):
            acc += 0.5 * (state[gain + a * p + b] + state[gain + b * p + a]) * vector[b]
        out[a] = acc


@njit
def composite_rate(ws, lw, state, rate):
    r"""The composite law's rate ``[dφ̂/dt, d(Y_pf, Y_bf, τ_f, P)/dt]`` (order of :meth:`Composite.rate_context_into`).

    Reads the momentum columns of :func:`momentum_body`, the adapted regressor :math:`YP` and the
    law's s (``Q_YP``, ``Q_SL``) and the torque fed to the filter (``Q_TLAW``).
    """
    n, p, f, nin = int(ws[H_NV]), int(ws[H_P]), int(ws[H_F]), int(ws[H_NIN])
    q1 = p + 1
    ypf, ybf, tauf, gain = p, p + n * q1, p + 2 * n * q1, p + 2 * n * q1 + n
    lf = lw[L_LF]
    baug, ypm, ybm, ypa, yba, w = (
        int(lw[Q_BAUG]),
        int(lw[Q_YPM]),
        int(lw[Q_YBM]),
        int(lw[Q_YPA]),
        int(lw[Q_YBA]),
        int(lw[Q_W]),
    )
    eps, weight, psym, pw, g = int(lw[Q_EPS]), int(lw[Q_R]), int(lw[Q_PSYM]), int(lw[Q_PW]), int(lw[Q_G])
    yp, sl, tlaw, dqm = int(lw[Q_YP]), int(lw[Q_SL]), int(lw[Q_TLAW]), int(ws[O_DQ])
    viscous = f > nin
    csel = int(lw[Q_CSEL])
    selection = int(lw[L_CSEL])
    for i in range(n):  # augmented regressors [Y P_phi | Y theta_k], then W and the prediction error
        for a in range(q1):
            acc_p = 0.0
            acc_b = 0.0
            if selection and a < p:  # a column selection: P_phi picks column c of the full regressor
                c = int(lw[csel + a])
                if c < nin:
                    acc_p = lw[ypm + i * nin + c]
                    acc_b = lw[ybm + i * nin + c]
                elif c == nin + i:  # this joint's viscous column
                    acc_b = ws[dqm + i]
            else:
                for c in range(nin):
                    acc_p += lw[ypm + i * nin + c] * lw[baug + c * q1 + a]
                    acc_b += lw[ybm + i * nin + c] * lw[baug + c * q1 + a]
                if viscous:
                    acc_b += ws[dqm + i] * lw[baug + (nin + i) * q1 + a]
            lw[ypa + i * q1 + a] = acc_p
            lw[yba + i * q1 + a] = acc_b
            lw[w + i * q1 + a] = lf * (acc_p - state[ypf + i * q1 + a]) + state[ybf + i * q1 + a]
        acc = 0.0
        for a in range(p):
            acc += lw[w + i * q1 + a] * state[a]
        lw[eps + i] = (acc + lw[w + i * q1 + p]) - state[tauf + i]
    gain_state = state[gain : gain + p * p]
    sym = lw[psym : psym + p * p]
    for a in range(p):  # the symmetrized P (upper triangle, mirrored)
        for b in range(a, p):
            value = 0.5 * (gain_state[a * p + b] + gain_state[b * p + a])
            sym[a * p + b] = value
            sym[b * p + a] = value
    gvec = lw[g : g + p]
    for a in range(p):  # g = (Y P)^T s + W^T (R eps)
        acc_s = 0.0
        acc_e = 0.0
        for i in range(n):
            acc_s += lw[yp + i * p + a] * lw[sl + i]
            acc_e += lw[w + i * q1 + a] * (lw[weight + i] * lw[eps + i])
        gvec[a] = acc_s + acc_e
    wmat = lw[w : w + n * q1]
    pwm = lw[pw : pw + p * n]
    sums = np.empty(n)  # P W^T's row sums, accumulated beside P g's (independent chains, same order)
    for a in range(p):  # rate = -P g and P W^T, one pass over each row of P
        row = a * p
        acc = 0.0
        for i in range(n):
            sums[i] = 0.0
        for b in range(p):
            pab = sym[row + b]
            acc += pab * gvec[b]
            for i in range(n):
                sums[i] += pab * wmat[i * q1 + b]
        rate[a] = -acc
        for i in range(n):
            pwm[a * n + i] = sums[i]
    for i in range(n):  # the filters
        for a in range(q1):
            rate[ypf + i * q1 + a] = lf * (lw[ypa + i * q1 + a] - state[ypf + i * q1 + a])
            rate[ybf + i * q1 + a] = lf * (lw[yba + i * q1 + a] - state[ybf + i * q1 + a])
        rate[tauf + i] = lf * (lw[tlaw + i] - state[tauf + i])
    forgetting = lw[L_FORGET]
    lam = 0.0
    if forgetting > 0.0:
        norm = 0.0
        for a in range(p * p):
            norm += lw[psym + a] * lw[psym + a]
        lam = forgetting * max(0.0, 1.0 - math.sqrt(norm) / lw[L_KBOUND])
    weights = lw[weight : weight + n]
    for a in range(p):  # symmetric: the upper triangle, mirrored
        for b in range(a, p):
            acc = 0.0
            for i in range(n):
                acc += (pwm[a * n + i] * weights[i]) * pwm[b * n + i]
            value = -acc
            if forgetting > 0.0:
                value += lam * sym[a * p + b]
            rate[gain + a * p + b] = value
            rate[gain + b * p + a] = value
