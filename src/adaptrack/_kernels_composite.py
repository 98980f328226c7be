r"""The Numba kernels of the composite law (:class:`~adaptrack.adaptation.Composite`) in the general loop.

Per RK4 stage, after Pinocchio's ``computeJointJacobiansTimeVariation`` at the measurement,
:func:`momentum_body` turns each body's local Jacobian :math:`J_b` and its time variation
:math:`\dot J_b` (velocity :math:`v_b = J_b\dot q`) into its columns of the
generalized-momentum regressors (:mod:`adaptrack.adaptation.momentum`):
:math:`Y_p\theta = M\dot q`, :math:`Y_b\theta = g - C^T\dot q` (+ the viscous column), each row
a pairing :math:`a^TI(\theta)v` of a motion with a momentum,

.. math:: a^T I v = m\,a_\nu\!\cdot\nu + h\cdot(a_\nu\times\omega + \nu\times a_\omega)
          + a_\omega^T I\,\omega ,

with :math:`a = J_{b,k}` (momentum) and :math:`\dot J_{b,k} + v_b\times J_{b,k}` paired with
:math:`v_b` (:math:`C^T\dot q`); :math:`Y_g` is Pinocchio's standard regressor at
:math:`(q, 0, 0)` (:func:`momentum_gravity`), the same rows as the pairing of :math:`J_{b,k}`
with the gravity motion. :func:`composite_rate` is then the law (filters, prediction error,
:math:`\dot{\hat\phi} = -P(Y^Ts + W^TR\varepsilon)`, the Riccati equation of :math:`P` with
bounded-gain forgetting) on the law workspace ``lw`` (:class:`~adaptrack.compiled_layout.LawLayout`);
plain loops, no ``np.linalg``.
"""

from __future__ import annotations

import math

import numba

from .compiled_layout import (
    H_F, H_NIN, H_NV, H_P, L_CSEL, L_FORGET, L_KBOUND, L_LF, O_DQ, Q_BAUG, Q_CSEL, Q_EPS, Q_G, Q_M, Q_PSYM,
    Q_PW, Q_R, Q_SL, Q_TLAW, Q_W, Q_YBA, Q_YBM, Q_YP, Q_YPA, Q_YPM,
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
def momentum_body(ws, lw, body, jac, djac):
    r"""Body ``body``'s ten columns of :math:`Y_p` and of :math:`Y_{C^T}` (its velocity :math:`v_b = J_b\dot q`)."""
    n, nin, dqm = int(ws[H_NV]), int(ws[H_NIN]), int(ws[O_DQ])
    ypm, yct, scratch = int(lw[Q_YPM]), int(lw[Q_YBM]), int(lw[Q_M])
    a_ct = lw[scratch : scratch + 6]
    v = lw[scratch + 6 : scratch + 12]
    for r in range(6):
        acc = 0.0
        for k in range(n):
            acc += jac[r, k] * ws[dqm + k]
        v[r] = acc
    column = 10 * body
    for k in range(n):
        a = jac[:, k]
        _pairing(a, v, lw, ypm + k * nin + column)
        # d v_b / d q_k = dJ_k + v_b x J_k (motion cross product, [linear; angular])
        a_ct[0] = (v[4] * a[2] - v[5] * a[1]) + (v[1] * a[5] - v[2] * a[4])
        a_ct[1] = (v[5] * a[0] - v[3] * a[2]) + (v[2] * a[3] - v[0] * a[5])
        a_ct[2] = (v[3] * a[1] - v[4] * a[0]) + (v[0] * a[4] - v[1] * a[3])
        a_ct[3] = v[4] * a[5] - v[5] * a[4]
        a_ct[4] = v[5] * a[3] - v[3] * a[5]
        a_ct[5] = v[3] * a[4] - v[4] * a[3]
        for i in range(6):
            a_ct[i] += djac[i, k]
        _pairing(a_ct, v, lw, yct + k * nin + column)


@njit
def momentum_gravity(ws, lw, y_g):
    r""":math:`Y_b = Y_g - Y_{C^T}` over the inertial columns, :math:`Y_g` the standard regressor at (q, 0, 0)."""
    n, nin = int(ws[H_NV]), int(ws[H_NIN])
    yb = int(lw[Q_YBM])
    for k in range(n):
        for c in range(nin):
            lw[yb + k * nin + c] = y_g[k, c] - lw[yb + k * nin + c]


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
    baug, ypm, ybm, ypa, yba, w = (int(lw[Q_BAUG]), int(lw[Q_YPM]), int(lw[Q_YBM]), int(lw[Q_YPA]),
                                   int(lw[Q_YBA]), int(lw[Q_W]))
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
    for a in range(p):
        for b in range(p):
            lw[psym + a * p + b] = 0.5 * (state[gain + a * p + b] + state[gain + b * p + a])
    for a in range(p):  # g = (Y P)^T s + W^T (R eps)
        acc_s = 0.0
        acc_e = 0.0
        for i in range(n):
            acc_s += lw[yp + i * p + a] * lw[sl + i]
            acc_e += lw[w + i * q1 + a] * (lw[weight + i] * lw[eps + i])
        lw[g + a] = acc_s + acc_e
    for a in range(p):
        acc = 0.0
        for b in range(p):
            acc += lw[psym + a * p + b] * lw[g + b]
        rate[a] = -acc
    for i in range(n):  # the filters
        for a in range(q1):
            rate[ypf + i * q1 + a] = lf * (lw[ypa + i * q1 + a] - state[ypf + i * q1 + a])
            rate[ybf + i * q1 + a] = lf * (lw[yba + i * q1 + a] - state[ybf + i * q1 + a])
        rate[tauf + i] = lf * (lw[tlaw + i] - state[tauf + i])
    for a in range(p):  # P W^T, then dP = -(P W^T) R (P W^T)^T (+ forgetting)
        for i in range(n):
            acc = 0.0
            for b in range(p):
                acc += lw[psym + a * p + b] * lw[w + i * q1 + b]
            lw[pw + a * n + i] = acc
    forgetting = lw[L_FORGET]
    lam = 0.0
    if forgetting > 0.0:
        norm = 0.0
        for a in range(p * p):
            norm += lw[psym + a] * lw[psym + a]
        lam = forgetting * max(0.0, 1.0 - math.sqrt(norm) / lw[L_KBOUND])
    for a in range(p):  # symmetric: the upper triangle, mirrored
        for b in range(a, p):
            acc = 0.0
            for i in range(n):
                acc += (lw[pw + a * n + i] * lw[weight + i]) * lw[pw + b * n + i]
            value = -acc
            if forgetting > 0.0:
                value += lam * lw[psym + a * p + b]
            rate[gain + a * p + b] = value
            rate[gain + b * p + a] = value
