"""The Numba kernels of the general continuous loop (:mod:`adaptrack.engines.compiled_laws`).

The loop of :mod:`adaptrack.engines.compiled` with what the plain one leaves out: the controller reads a
noisy measurement, the plant receives the noisy, saturated torque, and the law is the gradient or
the physically consistent one with the robust modifications (dead-zone, σ-modification,
parameter bounds) and saturation awareness. Per RK4 stage: :func:`general_pre` (stage state,
measurement, errors), the plan's Pinocchio calls at the measurement, one ``general_post_*``
(the adapted regressor :math:`YP` and known torque, :func:`law_terms`, the applied torque and
ABA's input), ABA at the true state; :func:`general_step` closes a step and opens the next.

Two arrays: the workspace of :mod:`adaptrack.engines.compiled` (``ws``, header ``H_*``, fields ``O_*``)
and the law workspace (``lw``, header ``L_*``, fields ``Q_*``, :class:`~adaptrack.engines.compiled_layout.LawLayout`).
No ``np.dot`` / ``np.linalg``: plain loops (no SciPy at import, results independent of BLAS).
"""

from __future__ import annotations

import math

import numba

from adaptrack.engines._kernels import plant_effort, plant_pre, reference
from adaptrack.engines._kernels_composite import composite_gain_times, composite_rate
from adaptrack.engines.compiled_layout import (
    H_ARMATURE,
    H_BOUND,
    H_COUL_EPS,
    H_DT,
    H_F,
    H_NIN,
    H_NV,
    H_P,
    H_PERIOD,
    H_PLAN,
    H_SATURATION,
    L_BOUNDS,
    L_DEADZONE,
    L_GAMMA_FULL,
    L_LAW,
    L_NB,
    L_NI,
    L_NVISC,
    L_SAT_AWARE,
    L_SIGMA,
    L_VGAMMA,
    L_VLOG,
    LAW_COMPOSITE,
    LAW_GRADIENT,
    O_BKN,
    O_DDQR,
    O_DQ,
    O_K,
    O_KD,
    O_KNOWN,
    O_LIM,
    O_MDQ,
    O_MQ,
    O_S,
    O_SEL,
    O_TAPP,
    O_TAU,
    O_X,
    O_XS,
    PLAN_COLUMNS,
    Q_BGAM,
    Q_BIDX,
    Q_CENTER,
    Q_EB,
    Q_G,
    Q_GAMMA,
    Q_LOWER,
    Q_M,
    Q_PEND,
    Q_PINV,
    Q_RATE,
    Q_SATLIM,
    Q_SL,
    Q_T1,
    Q_T2,
    Q_TAPP0,
    Q_TCMD0,
    Q_TK,
    Q_TLAW,
    Q_UPPER,
    Q_VIDX,
    Q_YF,
    Q_YP,
)

njit = numba.njit(cache=True, nogil=True)


@njit
def gain_times(ws, lw, phi, vector, out):
    r"""The law's current gain applied to ``vector``.

    :math:`\Gamma v`; the composite law's :math:`P(t)v` (``phi`` is then the whole controller state,
    P after the filters); or the
    natural gradient's :math:`\gamma_b H_b^{-1} v_b = \gamma_b\,E^{-1}(J_b S J_b)` per body
    (``tr(E_a S) = v_a``) and :math:`\gamma_v \hat b^2 v` (rule ``log``) or :math:`\gamma_v v`
    on the viscous entries.
    """
    p = int(ws[H_P])
    if int(lw[L_LAW]) == LAW_COMPOSITE:
        composite_gain_times(ws, lw, phi, vector, out)
        return
    if int(lw[L_LAW]) == LAW_GRADIENT:
        gam = int(lw[Q_GAMMA])
        if int(lw[L_GAMMA_FULL]) == 0:
            for a in range(p):
                out[a] = lw[gam + a * p + a] * vector[a]
        else:
            for a in range(p):
                acc = 0.0
                for b in range(p):
                    acc += lw[gam + a * p + b] * vector[b]
                out[a] = acc
        return
    bidx, bgam, basis, pinv, scratch = int(lw[Q_BIDX]), int(lw[Q_BGAM]), int(lw[Q_EB]), int(lw[Q_PINV]), int(lw[Q_M])
    jm, sm, xm = scratch, scratch + 16, scratch + 32
    for body in range(int(lw[L_NB])):
        rows = bidx + 10 * body
        for k in range(16):  # J = sum_a theta_a E_a ; S from tr(E_a S) = v_a
            acc_j = 0.0
            acc_s = 0.0
            for a in range(10):
                acc_j += phi[int(lw[rows + a])] * lw[basis + a * 16 + k]
                acc_s += lw[pinv + k * 10 + a] * vector[int(lw[rows + a])]
            lw[jm + k] = acc_j
            lw[sm + k] = acc_s
        for i in range(4):  # X = (J S) J, into xm (J S first, then times J)
            for j in range(4):
                acc = 0.0
                for c in range(4):
                    acc += lw[jm + i * 4 + c] * lw[sm + c * 4 + j]
                lw[xm + i * 4 + j] = acc
        for i in range(4):
            for j in range(4):
                acc = 0.0
                for c in range(4):
                    acc += lw[xm + i * 4 + c] * lw[jm + c * 4 + j]
                lw[sm + i * 4 + j] = acc  # S is free again: X = J S J
        for i in range(4):  # symmetrized, as physical.from_pseudo_inertia does
            for j in range(4):
                lw[xm + i * 4 + j] = 0.5 * (lw[sm + i * 4 + j] + lw[sm + j * 4 + i])
        gamma = lw[bgam + body]
        for a in range(10):
            acc = 0.0
            for k in range(16):
                acc += lw[xm + k] * lw[pinv + k * 10 + a]
            out[int(lw[rows + a])] = gamma * acc
    vidx, vgamma, vlog = int(lw[Q_VIDX]), lw[L_VGAMMA], int(lw[L_VLOG])
    for v in range(int(lw[L_NVISC])):
        a = int(lw[vidx + v])
        scale = vgamma * (phi[a] * phi[a]) if vlog else vgamma
        out[a] = scale * vector[a]


@njit
def law_terms(ws, lw, phi, tau, rate):
    r""":math:`\tau = YP\hat\phi + Y\theta_k - K_D s` and the modified law's rate.

    In the order of :meth:`SlotineLi._general_rate`: dead-zoned s, zeroed on saturated joints; the law's rate
    :math:`-G(YP)^Ts` (the composite law's, :mod:`adaptrack.engines._kernels_composite`, with its
    internal states' rates); σ-modification :math:`-\sigma G(\hat\phi - \phi_0)`; parameter
    bounds. ``phi`` and ``rate``: the controller's state and its rate (estimates first).
    """
    n, p = int(ws[H_NV]), int(ws[H_P])
    yp, tk, s, kd = int(lw[Q_YP]), int(lw[Q_TK]), int(ws[O_S]), int(ws[O_KD])
    for i in range(n):
        acc = 0.0
        for a in range(p):
            acc += lw[yp + i * p + a] * phi[a]
        acc += lw[tk + i]
        feedback = 0.0
        for j in range(n):
            feedback += ws[kd + i * n + j] * ws[s + j]
        tau[i] = acc - feedback
    sl = int(lw[Q_SL])
    deadzone = lw[L_DEADZONE]
    factor = 1.0
    if deadzone > 0.0:
        norm = 0.0
        for i in range(n):
            norm += ws[s + i] * ws[s + i]
        norm = math.sqrt(norm)
        factor = 0.0 if norm <= deadzone else 1.0 - deadzone / norm
    for i in range(n):
        lw[sl + i] = ws[s + i] * factor if deadzone > 0.0 else ws[s + i]
    if int(lw[L_SAT_AWARE]):
        lim = int(lw[Q_SATLIM])
        for i in range(n):
            if abs(tau[i]) >= lw[lim + i]:
                lw[sl + i] = 0.0
    if int(lw[L_LAW]) == LAW_COMPOSITE:  # fed the torque the plant receives as far as the controller knows
        tlaw = int(lw[Q_TLAW])
        for i in range(n):
            value = tau[i]
            if int(lw[L_SAT_AWARE]):
                limit = lw[int(lw[Q_SATLIM]) + i]
                value = limit if value > limit else -limit if value < -limit else value
            lw[tlaw + i] = value
        composite_rate(ws, lw, phi, rate)
    else:
        g = lw[int(lw[Q_G]) : int(lw[Q_G]) + p]
        for a in range(p):
            acc = 0.0
            for i in range(n):
                acc += lw[yp + i * p + a] * lw[sl + i]
            g[a] = acc
        gain_times(ws, lw, phi, g, rate)
        for a in range(p):
            rate[a] = -rate[a]
    sigma = lw[L_SIGMA]
    if sigma > 0.0:
        t1, t2, center = int(lw[Q_T1]), int(lw[Q_T2]), int(lw[Q_CENTER])
        for a in range(p):
            lw[t1 + a] = phi[a] - lw[center + a]
        gain_times(ws, lw, phi, lw[t1 : t1 + p], lw[t2 : t2 + p])
        for a in range(p):
            rate[a] -= sigma * lw[t2 + a]
    if int(lw[L_BOUNDS]):
        lower, upper = int(lw[Q_LOWER]), int(lw[Q_UPPER])
        for a in range(p):
            if (phi[a] >= lw[upper + a] and rate[a] > 0.0) or (phi[a] <= lw[lower + a] and rate[a] < 0.0):
                rate[a] = 0.0


@njit
def adapted_regressor(ws, lw, y1, y2):
    r""":math:`YP` and :math:`Y\theta_k` from the two polarized regressors (full Y row by row)."""
    n, p, f, nin = int(ws[H_NV]), int(ws[H_P]), int(ws[H_F]), int(ws[H_NIN])
    yf, yp, tk = int(lw[Q_YF]), int(lw[Q_YP]), int(lw[Q_TK])
    dqm, ddqr, known, sel = int(ws[O_DQ]), int(ws[O_DDQR]), int(ws[O_KNOWN]), int(ws[O_SEL])
    coul_eps, armature = ws[H_COUL_EPS], int(ws[H_ARMATURE])
    for i in range(n):
        row = yf + i * f
        for c in range(nin):
            lw[row + c] = 2.0 * y1[i, c] - y2[i, c]
        for c in range(nin, f):
            lw[row + c] = 0.0
        col = nin + i  # per-joint blocks: viscous (measured dq), Coulomb tanh(dq/eps), armature
        lw[row + col] = ws[dqm + i]
        if coul_eps > 0.0:
            col += n
            lw[row + col] = math.tanh(ws[dqm + i] / coul_eps)
        if armature:
            col += n
            lw[row + col] = ws[ddqr + i]
        acc = 0.0
        for c in range(f):
            acc += lw[row + c] * ws[known + c]
        lw[tk + i] = acc
        if int(ws[H_PLAN]) == PLAN_COLUMNS:
            for a in range(p):
                lw[yp + i * p + a] = lw[row + int(ws[sel + a])]
        else:
            for a in range(p):
                acc = 0.0
                for c in range(f):
                    acc += lw[row + c] * ws[sel + c * p + a]
                lw[yp + i * p + a] = acc


@njit
def adapted_body(ws, lw, t1, a1, t2, a2, jac):
    r"""The same for one adapted body: :math:`YP = J^T(2A_1 - A_2)`, known part :math:`2t_1 - t_2 + B_k\dot q`."""
    n, p = int(ws[H_NV]), int(ws[H_P])
    yp, tk, dqm, bkn = int(lw[Q_YP]), int(lw[Q_TK]), int(ws[O_DQ]), int(ws[O_BKN])
    for i in range(n):
        for c in range(p):
            acc = 0.0
            for r in range(6):
                acc += jac[r, i] * (2.0 * a1[r, c] - a2[r, c])
            lw[yp + i * p + c] = acc
        lw[tk + i] = (2.0 * t1[i] - t2[i]) + ws[bkn + i] * ws[dqm + i]


@njit
def general_pre(ws, lw, table, ddq, noise_q, noise_dq, k, stage):
    """Stage state x + c dt k_{stage-1} (storing the previous stage's ABA result), the measurement, the errors.

    The measurement (state + the step's noise) goes into ``O_MQ`` / ``O_MDQ``.
    """
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p + int(lw[L_NI])
    x, xs = int(ws[O_X]), int(ws[O_XS])
    if stage == 0:
        for i in range(m):
            ws[xs + i] = ws[x + i]
        row = 2 * k
    else:
        prev = int(ws[O_K]) + (stage - 1) * m
        for i in range(n):
            ws[prev + n + i] = ddq[i]
        h = ws[H_DT] if stage == 3 else 0.5 * ws[H_DT]
        for i in range(m):
            ws[xs + i] = ws[x + i] + ws[prev + i] * h
        row = 2 * k + 1 if stage < 3 else 2 * k + 2
    mq, mdq = int(ws[O_MQ]), int(ws[O_MDQ])
    for j in range(n):
        ws[mq + j] = ws[xs + j] + noise_q[k, j] if noise_q.shape[0] else ws[xs + j]
        ws[mdq + j] = ws[xs + n + j] + noise_dq[k, j] if noise_dq.shape[0] else ws[xs + n + j]
    reference(ws, ws[mq : mq + n], ws[mdq : mdq + n], table[row, :n], table[row, n : 2 * n], table[row, 2 * n : 3 * n])


@njit
def _general_close(ws, lw, noise_tau, k, stage):
    """The dq slope, the applied torque sat(tau (1 + sigma xi)) and ABA's input at the true dq."""
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p + int(lw[L_NI])
    xs, kc, tcmd, tapp, lim = int(ws[O_XS]), int(ws[O_K]) + stage * m, int(ws[O_TAU]), int(ws[O_TAPP]), int(ws[O_LIM])
    for i in range(n):
        ws[kc + i] = ws[xs + n + i]
    saturate = int(ws[H_SATURATION])
    for j in range(n):
        value = ws[tcmd + j]
        if noise_tau.shape[0]:
            value = value * noise_tau[k, j]
        if saturate:
            if value > ws[lim + j]:
                value = ws[lim + j]
            elif value < -ws[lim + j]:
                value = -ws[lim + j]
        ws[tapp + j] = value
    if stage == 0:
        c0, a0 = int(lw[Q_TCMD0]), int(lw[Q_TAPP0])
        for i in range(n):
            lw[c0 + i] = ws[tcmd + i]
            lw[a0 + i] = ws[tapp + i]
    plant_effort(ws, ws[xs + n : xs + 2 * n], ws[tapp : tapp + n])


@njit
def general_post_regressor(ws, lw, y1, y2, noise_tau, k, stage):
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p + int(lw[L_NI])
    xs, kc, tau = int(ws[O_XS]), int(ws[O_K]) + stage * m, int(ws[O_TAU])
    adapted_regressor(ws, lw, y1, y2)
    law_terms(ws, lw, ws[xs + 2 * n : xs + m], ws[tau : tau + n], ws[kc + 2 * n : kc + m])
    _general_close(ws, lw, noise_tau, k, stage)


@njit
def general_post_body(ws, lw, t1, a1, t2, a2, jac, noise_tau, k, stage):
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p + int(lw[L_NI])
    xs, kc, tau = int(ws[O_XS]), int(ws[O_K]) + stage * m, int(ws[O_TAU])
    adapted_body(ws, lw, t1, a1, t2, a2, jac)
    law_terms(ws, lw, ws[xs + 2 * n : xs + m], ws[tau : tau + n], ws[kc + 2 * n : kc + m])
    _general_close(ws, lw, noise_tau, k, stage)


@njit
def general_step(ws, lw, table, ddq, states, torques, commands, noise_q, noise_dq, k):
    """Close step k-1 (RK4 combination, logs of x_k and of step k-1's applied and commanded torques), open step k.

    False when x_k or that command is not finite or beyond the bound.
    """
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p + int(lw[L_NI])
    x, k1 = int(ws[O_X]), int(ws[O_K])
    bound = ws[H_BOUND]
    ok = True
    if k > 0:
        k2, k3, k4 = k1 + m, k1 + 2 * m, k1 + 3 * m
        for i in range(n):
            ws[k4 + n + i] = ddq[i]
        sixth = ws[H_DT] / 6.0
        for i in range(m):
            acc = ws[k1 + i] + ws[k2 + i] * 2.0
            acc += ws[k3 + i] * 2.0
            acc += ws[k4 + i]
            acc *= sixth
            value = ws[x + i] + acc
            ws[x + i] = value
            states[k, i] = value
            ok = ok and math.isfinite(value) and abs(value) <= bound
        c0, a0 = int(lw[Q_TCMD0]), int(lw[Q_TAPP0])
        for i in range(n):
            torques[k - 1, i] = lw[a0 + i]
            commands[k - 1, i] = lw[c0 + i]
            ok = ok and math.isfinite(lw[c0 + i]) and abs(lw[c0 + i]) <= bound
    if ok and k < states.shape[0] - 1:
        general_pre(ws, lw, table, ddq, noise_q, noise_dq, k, 0)
    return ok


# -- sampled (digital) control: the law at the sample instants, Euler over the period, ZOH torque ------


@njit
def general_sampled_step(ws, lw, table, ddq, states, torques, commands, noise_q, noise_dq, k, control):
    """Close step k-1 (plant RK4; the pending controller states at a sample boundary; logs; bound check), open k.

    At a sample boundary the controller's pending states, estimates and law states alike are taken; step k opens:
    at a control instant the
    measurement and the errors, else plant stage 0 (:func:`adaptrack.engines._kernels.sampled_step`'s order).

    Returns False when x_k or the commanded torque of step k-1 is beyond the bound (or NaN).
    """
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p + int(lw[L_NI])
    stride = 2 * n + p  # the RK4 slopes' stride of plant_pre
    x, k1 = int(ws[O_X]), int(ws[O_K])
    bound = ws[H_BOUND]
    ok = True
    if k > 0:
        k2, k3, k4 = k1 + stride, k1 + 2 * stride, k1 + 3 * stride
        for i in range(n):
            ws[k4 + n + i] = ddq[i]
        sixth = ws[H_DT] / 6.0
        for i in range(2 * n):
            acc = ws[k1 + i] + ws[k2 + i] * 2.0
            acc += ws[k3 + i] * 2.0
            acc += ws[k4 + i]
            acc *= sixth
            ws[x + i] = ws[x + i] + acc
        if control:  # k is a sample instant: the states computed at the last one take effect
            pend = int(lw[Q_PEND])
            for a in range(m - 2 * n):
                ws[x + 2 * n + a] = lw[pend + a]
        for i in range(m):
            states[k, i] = ws[x + i]
            ok = ok and abs(ws[x + i]) <= bound
        tapp, tcmd = int(ws[O_TAPP]), int(ws[O_TAU])
        for i in range(n):
            torques[k - 1, i] = ws[tapp + i]
            commands[k - 1, i] = ws[tcmd + i]
            ok = ok and abs(ws[tcmd + i]) <= bound
    if not ok or k >= states.shape[0] - 1:
        return ok
    if control:
        i = k // int(round(ws[H_PERIOD] / ws[H_DT]))
        mq, mdq = int(ws[O_MQ]), int(ws[O_MDQ])
        for j in range(n):
            ws[mq + j] = ws[x + j] + (noise_q[i, j] if noise_q.shape[0] else 0.0)
            ws[mdq + j] = ws[x + n + j] + (noise_dq[i, j] if noise_dq.shape[0] else 0.0)
        reference(
            ws,
            ws[mq : mq + n],
            ws[mdq : mdq + n],
            table[2 * k, :n],
            table[2 * k, n : 2 * n],
            table[2 * k, 2 * n : 3 * n],
        )
    else:
        plant_pre(ws, ddq, 0)
    return ok


@njit
def _general_sampled_close(ws, lw, noise_tau, i):
    """After the law: the pending Euler update x + T rate, the applied torque, plant stage 0."""
    n, p = int(ws[H_NV]), int(ws[H_P])
    x, pend, rate = int(ws[O_X]), int(lw[Q_PEND]), int(lw[Q_RATE])
    period = ws[H_PERIOD]
    for a in range(p + int(lw[L_NI])):
        lw[pend + a] = ws[x + 2 * n + a] + period * lw[rate + a]
    tcmd, tapp, lim = int(ws[O_TAU]), int(ws[O_TAPP]), int(ws[O_LIM])
    saturate = int(ws[H_SATURATION])
    for j in range(n):
        value = ws[tcmd + j]
        if noise_tau.shape[0]:
            value = value * noise_tau[i, j]
        if saturate:
            if value > ws[lim + j]:
                value = ws[lim + j]
            elif value < -ws[lim + j]:
                value = -ws[lim + j]
        ws[tapp + j] = value
    plant_pre(ws, ws[tapp : tapp + n], 0)  # (ddq is not read at stage 0)


@njit
def general_sampled_regressor(ws, lw, y1, y2, noise_tau, i):
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p + int(lw[L_NI])
    x, tau, rate = int(ws[O_X]), int(ws[O_TAU]), int(lw[Q_RATE])
    adapted_regressor(ws, lw, y1, y2)
    law_terms(ws, lw, ws[x + 2 * n : x + m], ws[tau : tau + n], lw[rate : rate + m - 2 * n])
    _general_sampled_close(ws, lw, noise_tau, i)


@njit
def general_sampled_body(ws, lw, t1, a1, t2, a2, jac, noise_tau, i):
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p + int(lw[L_NI])
    x, tau, rate = int(ws[O_X]), int(ws[O_TAU]), int(lw[Q_RATE])
    adapted_body(ws, lw, t1, a1, t2, a2, jac)
    law_terms(ws, lw, ws[x + 2 * n : x + m], ws[tau : tau + n], lw[rate : rate + m - 2 * n])
    _general_sampled_close(ws, lw, noise_tau, i)


KERNELS = {
    "general_sampled_step": general_sampled_step,
    "general_sampled_regressor": general_sampled_regressor,
    "general_sampled_body": general_sampled_body,
    "plant_pre": plant_pre,
    "general_pre": general_pre,
    "general_post_regressor": general_post_regressor,
    "general_post_body": general_post_body,
    "general_step": general_step,
    "gain_times": gain_times,
}
