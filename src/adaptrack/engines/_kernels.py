"""The Numba kernels of :mod:`adaptrack.engines.compiled` (imported on first use: this imports Numba).

Module-level functions, so that Numba's on-disk cache (``cache=True``) holds them and calls
between them: compiled once per installation, loaded in ~0.3 s afterwards. The workspace
layout (header slots ``H_*``, field offsets ``O_*``) is :mod:`adaptrack.engines.compiled`'s; see there
for what each kernel is for.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from adaptrack.engines.compiled_layout import (  # the workspace layout
    H_ARMATURE,
    H_BOUND,
    H_COUL_EPS,
    H_DT,
    H_F,
    H_GAMMA_FULL,
    H_NIN,
    H_NV,
    H_P,
    H_PERIOD,
    H_PLAN,
    H_PLANT_EPS,
    H_SATURATION,
    INV_SQRT2,
    O_AS,
    O_BKN,
    O_BPL,
    O_DDQR,
    O_DE,
    O_DQ,
    O_DQR,
    O_E,
    O_EFF,
    O_FCPL,
    O_G,
    O_GAM,
    O_JS,
    O_K,
    O_KD,
    O_KNOWN,
    O_LAM,
    O_LIM,
    O_MDQ,
    O_MQ,
    O_PEND,
    O_RATE,
    O_S,
    O_SEL,
    O_TAPP,
    O_TAU,
    O_TAU0,
    O_TH,
    O_V1,
    O_V2,
    O_X,
    O_XS,
    PLAN_BASIS,
    PLAN_COLUMNS,
)

njit = numba.njit(cache=True, nogil=True)


@njit
def reference(ws, q, dq, q_d, dq_d, ddq_d):
    """Errors, s, dq_r, ddq_r and the polarized velocities v1, v2 (lesson, section 3)."""
    n = int(ws[H_NV])
    e, de, dqm = int(ws[O_E]), int(ws[O_DE]), int(ws[O_DQ])
    for i in range(n):
        ws[e + i] = q[i] - q_d[i]
        ws[de + i] = dq[i] - dq_d[i]
        ws[dqm + i] = dq[i]
    lam = int(ws[O_LAM])
    s, dqr, ddqr, v1, v2 = int(ws[O_S]), int(ws[O_DQR]), int(ws[O_DDQR]), int(ws[O_V1]), int(ws[O_V2])
    for i in range(n):
        lam_e = 0.0
        lam_de = 0.0
        for j in range(n):
            lam_e += ws[lam + i * n + j] * ws[e + j]
            lam_de += ws[lam + i * n + j] * ws[de + j]
        ws[s + i] = ws[de + i] + lam_e
        ws[dqr + i] = dq_d[i] - lam_e
        ws[ddqr + i] = ddq_d[i] - lam_de
        quarter = ws[dqr + i] * 0.25
        ws[v1 + i] = (dq[i] + quarter) * INV_SQRT2
        ws[v2 + i] = dq[i] - quarter


@njit
def rate_and_feedback(ws, tau, rate):
    """tau -= K_D s; rate = -Gamma P^T g with g = Y^T s in ws[O_G] (full-space layout)."""
    n, p = int(ws[H_NV]), int(ws[H_P])
    s, kd, g, sel, gam = int(ws[O_S]), int(ws[O_KD]), int(ws[O_G]), int(ws[O_SEL]), int(ws[O_GAM])
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += ws[kd + i * n + j] * ws[s + j]
        tau[i] -= acc
    plan = int(ws[H_PLAN])
    projected = ws[int(ws[O_TH]) : int(ws[O_TH]) + p]  # theta_hat scratch is free again
    if plan == PLAN_COLUMNS:
        for a in range(p):
            projected[a] = ws[g + int(ws[sel + a])]
    elif plan == PLAN_BASIS:
        f = int(ws[H_F])
        for a in range(p):
            acc = 0.0
            for c in range(f):
                acc += ws[sel + c * p + a] * ws[g + c]
            projected[a] = acc
    else:  # body plan: g already holds the p adapted entries
        for a in range(p):
            projected[a] = ws[g + a]
    if int(ws[H_GAMMA_FULL]) == 0:
        for a in range(p):
            rate[a] = ws[gam + a] * projected[a]  # (-gamma) * projected
    else:
        for a in range(p):
            acc = 0.0
            for b in range(p):
                acc += ws[gam + a * p + b] * projected[b]
            rate[a] = -acc


@njit
def terms_regressor(ws, y1, y2, phi, tau, rate):
    """tau = Y theta_hat - K_D s and the gradient rate, from the two polarized regressors."""
    n, p, f, nin = int(ws[H_NV]), int(ws[H_P]), int(ws[H_F]), int(ws[H_NIN])
    th, g, known, sel = int(ws[O_TH]), int(ws[O_G]), int(ws[O_KNOWN]), int(ws[O_SEL])
    s, dqm, ddqr = int(ws[O_S]), int(ws[O_DQ]), int(ws[O_DDQR])
    # theta_hat = theta_k + P phi
    if int(ws[H_PLAN]) == PLAN_COLUMNS:
        for c in range(f):
            ws[th + c] = ws[known + c]
        for a in range(p):
            ws[th + int(ws[sel + a])] += phi[a]
    else:
        for c in range(f):
            acc = ws[known + c]
            for a in range(p):
                acc += ws[sel + c * p + a] * phi[a]
            ws[th + c] = acc
    for c in range(f):
        ws[g + c] = 0.0
    coul_eps = ws[H_COUL_EPS]
    armature = int(ws[H_ARMATURE])
    for i in range(n):
        si = ws[s + i]
        acc = 0.0
        for c in range(nin):
            y = 2.0 * y1[i, c] - y2[i, c]
            acc += y * ws[th + c]
            ws[g + c] += y * si
        # Per-joint blocks: viscous (measured dq), Coulomb tanh(dq/eps), armature (ddq_r).
        col = nin + i
        y = ws[dqm + i]
        acc += y * ws[th + col]
        ws[g + col] = y * si
        if coul_eps > 0.0:
            col += n
            y = math.tanh(ws[dqm + i] / coul_eps)
            acc += y * ws[th + col]
            ws[g + col] = y * si
        if armature:
            col += n
            y = ws[ddqr + i]
            acc += y * ws[th + col]
            ws[g + col] = y * si
        tau[i] = acc
    rate_and_feedback(ws, tau, rate)


@njit
def terms_body(ws, t1, a1, t2, a2, jac, phi, tau, rate):
    """The same for one adapted body: Y_p = J^T (2 A1 - A2), known part 2 t1 - t2 + B_k dq."""
    n, p = int(ws[H_NV]), int(ws[H_P])
    s, dqm, g, js, bkn, a_ = int(ws[O_S]), int(ws[O_DQ]), int(ws[O_G]), int(ws[O_JS]), int(ws[O_BKN]), int(ws[O_AS])
    for r in range(6):
        for c in range(10):
            ws[a_ + r * 10 + c] = 2.0 * a1[r, c] - a2[r, c]
    # J s (for Y_p^T s = A^T (J s)) and tau = J^T (A phi) + known
    for r in range(6):
        acc = 0.0
        for i in range(n):
            acc += jac[r, i] * ws[s + i]
        ws[js + r] = acc
    for c in range(p):
        acc = 0.0
        for r in range(6):
            acc += ws[a_ + r * 10 + c] * ws[js + r]
        ws[g + c] = acc
    wrench = ws[int(ws[O_TH]) : int(ws[O_TH]) + 6]
    for r in range(6):
        acc = 0.0
        for c in range(10):
            acc += ws[a_ + r * 10 + c] * phi[c]
        wrench[r] = acc
    for i in range(n):
        acc = 0.0
        for r in range(6):
            acc += jac[r, i] * wrench[r]
        tau[i] = acc + (2.0 * t1[i] - t2[i]) + ws[bkn + i] * ws[dqm + i]
    rate_and_feedback(ws, tau, rate)


@njit
def terms_known(ws, t1, t2, tau):
    """Computed torque on the fixed model: tau = 2 t1 - t2 + B dq - K_D s (two polarized RNEAs)."""
    n = int(ws[H_NV])
    dqm, bkn = int(ws[O_DQ]), int(ws[O_BKN])
    for i in range(n):
        tau[i] = (2.0 * t1[i] - t2[i]) + ws[bkn + i] * ws[dqm + i]
    rate_and_feedback(ws, tau, tau[:0])  # (nothing adapted: only the feedback)


@njit
def plant_effort(ws, dq, tau):
    """ABA's torque input: tau - B dq - f_c tanh(dq / eps_p) (the plant's friction)."""
    n = int(ws[H_NV])
    eff, bpl, fcpl = int(ws[O_EFF]), int(ws[O_BPL]), int(ws[O_FCPL])
    eps = ws[H_PLANT_EPS]
    for i in range(n):
        friction = ws[bpl + i] * dq[i]
        if eps > 0.0:
            friction += ws[fcpl + i] * math.tanh(dq[i] / eps)
        ws[eff + i] = tau[i] - friction


# -- RK4 stage entries (the simulation loop) ----------------------------------------------------


@njit
def rk4_pre(ws, table, ddq, k, stage):
    """Stage state x + c dt k_{stage-1} (storing the previous stage's ABA result), then errors."""
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p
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
    reference(
        ws, ws[xs : xs + n], ws[xs + n : xs + 2 * n], table[row, :n], table[row, n : 2 * n], table[row, 2 * n : 3 * n]
    )


@njit
def _post(ws, stage):
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p
    xs, kc, tau = int(ws[O_XS]), int(ws[O_K]) + stage * m, int(ws[O_TAU])
    for i in range(n):
        ws[kc + i] = ws[xs + n + i]
    if stage == 0:
        t0 = int(ws[O_TAU0])
        for i in range(n):
            ws[t0 + i] = ws[tau + i]
    plant_effort(ws, ws[xs + n : xs + 2 * n], ws[tau : tau + n])


@njit
def rk4_post_regressor(ws, y1, y2, stage):
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p
    xs, kc, tau = int(ws[O_XS]), int(ws[O_K]) + stage * m, int(ws[O_TAU])
    terms_regressor(ws, y1, y2, ws[xs + 2 * n : xs + m], ws[tau : tau + n], ws[kc + 2 * n : kc + m])
    _post(ws, stage)


@njit
def rk4_post_body(ws, t1, a1, t2, a2, jac, stage):
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p
    xs, kc, tau = int(ws[O_XS]), int(ws[O_K]) + stage * m, int(ws[O_TAU])
    terms_body(ws, t1, a1, t2, a2, jac, ws[xs + 2 * n : xs + m], ws[tau : tau + n], ws[kc + 2 * n : kc + m])
    _post(ws, stage)


@njit
def rk4_post_known(ws, t1, t2, stage):
    n, tau = int(ws[H_NV]), int(ws[O_TAU])
    terms_known(ws, t1, t2, ws[tau : tau + n])
    _post(ws, stage)


@njit
def rk4_step(ws, table, ddq, states, torques, k):
    """Close step k-1 and open step k (stage 0); returns False if x_k or tau_{k-1} is not finite.

    Closing: x += dt/6 (k1 + 2 k2 + 2 k3 + k4) with k4's ABA result ``ddq``; logs
    x_k and the torque of step k-1's first stage. ``k = 0`` only opens.
    """
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p
    x, k1 = int(ws[O_X]), int(ws[O_K])
    finite = True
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
            finite = finite and math.isfinite(value)
        t0 = int(ws[O_TAU0])
        for i in range(n):
            torques[k - 1, i] = ws[t0 + i]
            finite = finite and math.isfinite(ws[t0 + i])
    if finite and k < states.shape[0] - 1:
        rk4_pre(ws, table, ddq, k, 0)
    return finite


# -- sampled (digital) control entries: ZOH torque, Euler adaptation over the period ---------------


@njit
def plant_pre(ws, ddq, stage):
    """Plant-only RK4 stage under the held torque: stage state, dq slope and ABA's input."""
    n = int(ws[H_NV])
    m = 2 * n + int(ws[H_P])
    x, xs, k0 = int(ws[O_X]), int(ws[O_XS]), int(ws[O_K])
    if stage == 0:
        for i in range(2 * n):
            ws[xs + i] = ws[x + i]
    else:
        prev = k0 + (stage - 1) * m
        for i in range(n):
            ws[prev + n + i] = ddq[i]
        h = ws[H_DT] if stage == 3 else 0.5 * ws[H_DT]
        for i in range(2 * n):
            ws[xs + i] = ws[x + i] + ws[prev + i] * h
    kc = k0 + stage * m
    for i in range(n):
        ws[kc + i] = ws[xs + n + i]
    tapp = int(ws[O_TAPP])
    plant_effort(ws, ws[xs + n : xs + 2 * n], ws[tapp : tapp + n])


@njit
def sampled_step(ws, table, ddq, states, torques, commands, noise_q, noise_dq, k, control):
    """Close step k-1 (plant RK4; the pending estimates at a sample boundary; logs; bound check), then open step k.

    Open step k: measure and form the errors at a control instant, else plant stage 0.

    Returns False when x_k or the commanded torque of step k-1 is beyond the bound (or NaN).
    """
    n, p = int(ws[H_NV]), int(ws[H_P])
    m = 2 * n + p
    x, k1 = int(ws[O_X]), int(ws[O_K])
    bound = ws[H_BOUND]
    ok = True
    if k > 0:
        k2, k3, k4 = k1 + m, k1 + 2 * m, k1 + 3 * m
        for i in range(n):
            ws[k4 + n + i] = ddq[i]
        sixth = ws[H_DT] / 6.0
        for i in range(2 * n):
            acc = ws[k1 + i] + ws[k2 + i] * 2.0
            acc += ws[k3 + i] * 2.0
            acc += ws[k4 + i]
            acc *= sixth
            ws[x + i] = ws[x + i] + acc
        if control:  # k is a sample instant: the estimates computed at the last one take effect
            pend = int(ws[O_PEND])
            for a in range(p):
                ws[x + 2 * n + a] = ws[pend + a]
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
def _sampled_close(ws, noise_tau, i):
    """After the controller terms: the pending Euler update, the applied torque, plant stage 0."""
    n, p = int(ws[H_NV]), int(ws[H_P])
    x, pend, rate = int(ws[O_X]), int(ws[O_PEND]), int(ws[O_RATE])
    period = ws[H_PERIOD]
    for a in range(p):
        ws[pend + a] = ws[x + 2 * n + a] + period * ws[rate + a]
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
def sampled_regressor(ws, y1, y2, noise_tau, i):
    n, p = int(ws[H_NV]), int(ws[H_P])
    x, tau, rate = int(ws[O_X]), int(ws[O_TAU]), int(ws[O_RATE])
    terms_regressor(ws, y1, y2, ws[x + 2 * n : x + 2 * n + p], ws[tau : tau + n], ws[rate : rate + p])
    _sampled_close(ws, noise_tau, i)


@njit
def sampled_body(ws, t1, a1, t2, a2, jac, noise_tau, i):
    n, p = int(ws[H_NV]), int(ws[H_P])
    x, tau, rate = int(ws[O_X]), int(ws[O_TAU]), int(ws[O_RATE])
    terms_body(ws, t1, a1, t2, a2, jac, ws[x + 2 * n : x + 2 * n + p], ws[tau : tau + n], ws[rate : rate + p])
    _sampled_close(ws, noise_tau, i)


# -- the 1-DOF closed form (the numba engine's scalar plan) --------------------------------------------


@njit
def scalar_rk4(x, rows, known, plants, switches, gains, desired, states, taus, start, stop):
    """Steps start..stop-1 of the 1-DOF loop; returns the first non-finite step, or -1.

    ``rows`` (5, p) and ``known`` (5,): the regressor row and the known torque as
    ddq_r A + cos q U + sin q W + dq B + C0; ``plants`` (phases, 5): 1/M, b, g_c, g_s, g_0;
    ``switches``: first step of each phase; ``gains``: [lambda, k_D, -gamma_1..p];
    ``desired`` (6, n): q_d, dq_d, ddq_d at the grid points, then at the midpoints.
    ``x`` (2 + p) is the state at ``start`` and is advanced in place.
    """
    p = rows.shape[1]
    dt = gains[-1]
    half, sixth = 0.5 * dt, dt / 6.0
    lam, kd = gains[0], gains[1]
    ks = np.empty((4, 2 + p))
    xs = np.empty(2 + p)
    phase = 0
    while phase + 1 < switches.size and start >= switches[phase + 1]:
        phase += 1
    for k in range(start, stop):
        while phase + 1 < switches.size and k >= switches[phase + 1]:
            phase += 1
        inv_m, damping, gc, gs, g0 = (
            plants[phase, 0],
            plants[phase, 1],
            plants[phase, 2],
            plants[phase, 3],
            plants[phase, 4],
        )
        for stage in range(4):
            if stage == 0:
                for i in range(2 + p):
                    xs[i] = x[i]
                col, grid = k, 0
            else:
                h = dt if stage == 3 else half
                for i in range(2 + p):
                    xs[i] = x[i] + h * ks[stage - 1, i]
                col, grid = (k, 3) if stage < 3 else (k + 1, 0)
            q, dq = xs[0], xs[1]
            e, de = q - desired[grid, col], dq - desired[grid + 1, col]
            s = de + lam * e
            ddq_r = desired[grid + 2, col] - lam * de
            c, sn = math.cos(q), math.sin(q)
            tau = ddq_r * known[0] + c * known[1] + sn * known[2] + dq * known[3] + known[4]
            adaptive = 0.0
            for i in range(p):
                y = ddq_r * rows[0, i] + c * rows[1, i] + sn * rows[2, i] + dq * rows[3, i] + rows[4, i]
                adaptive += y * xs[2 + i]
                ks[stage, 2 + i] = gains[2 + i] * (y * s)
            tau += adaptive
            tau -= kd * s
            ks[stage, 0] = dq
            ks[stage, 1] = (tau - damping * dq - (gc * c + gs * sn + g0)) * inv_m
            if stage == 0:
                taus[k] = tau
        finite = math.isfinite(taus[k])
        for i in range(2 + p):
            x[i] = x[i] + sixth * (ks[0, i] + 2.0 * ks[1, i] + 2.0 * ks[2, i] + ks[3, i])
            states[k + 1, i] = x[i]
            finite = finite and math.isfinite(x[i])
        if not finite:
            return k
    return -1


KERNELS = {
    "scalar_rk4": scalar_rk4,
    "rk4_pre": rk4_pre,
    "rk4_post_regressor": rk4_post_regressor,
    "rk4_post_body": rk4_post_body,
    "rk4_post_known": rk4_post_known,
    "rk4_step": rk4_step,
    "plant_pre": plant_pre,
    "sampled_step": sampled_step,
    "sampled_regressor": sampled_regressor,
    "sampled_body": sampled_body,
}
