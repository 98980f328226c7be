"""The loops of :mod:`adaptrack.native`: :mod:`adaptrack.compiled`'s loops with no Python inside.

Each loop is the Python loop of :class:`~adaptrack.compiled.CompiledGradient` of the same name
(``run_rk4``, ``run_sampled``) written as one Numba function: the same kernels of
:mod:`adaptrack._kernels` in the same order, with the Pinocchio calls made through the C
functions of ``_native.cpp`` (declared below as external symbols; :class:`adaptrack.native.Bridge`
loads the library into LLVM's symbol table before importing this module). Pointers travel as
``uintp`` addresses; matrices come back row-major into the caller's scratch arrays.

A loop runs the steps ``start .. stop - 1`` and returns ``-1``, or, as the Python loops do,
``k - 1`` for the first step ``k`` whose closing was not finite (or beyond the bound).
"""

from __future__ import annotations

import numba
from numba import types

from ._kernels import (
    plant_pre,
    rk4_post_body,
    rk4_post_known,
    rk4_post_regressor,
    rk4_pre,
    rk4_step,
    sampled_body,
    sampled_regressor,
    sampled_step,
)
from .compiled_layout import H_NV, O_DDQR, O_EFF, O_MQ, O_V1, O_V2, O_XS

_ptr = types.uintp
aba = types.ExternalFunction("adaptrack_aba", types.void(_ptr, _ptr, _ptr, _ptr, _ptr, _ptr))
rnea = types.ExternalFunction("adaptrack_rnea", types.void(_ptr, _ptr, _ptr, _ptr, _ptr, _ptr))
regressor = types.ExternalFunction("adaptrack_regressor", types.void(_ptr, _ptr, _ptr, _ptr, _ptr, _ptr))
body_regressor = types.ExternalFunction("adaptrack_body_regressor", types.void(_ptr, _ptr, types.int64, _ptr))
joint_jacobian = types.ExternalFunction("adaptrack_joint_jacobian", types.void(_ptr, _ptr, _ptr, types.int64, _ptr))

njit = numba.njit(cache=True, nogil=True)


@njit
def _addresses(ws):
    """Addresses of the workspace vectors the Pinocchio calls read and write."""
    n = int(ws[H_NV])
    base = ws.ctypes.data
    q = base + 8 * int(ws[O_XS])  # the stage state [q, dq, ...]
    return (q, q + 8 * n, base + 8 * int(ws[O_MQ]), base + 8 * int(ws[O_V1]), base + 8 * int(ws[O_V2]),
            base + 8 * int(ws[O_DDQR]), base + 8 * int(ws[O_EFF]))


@njit
def _phase(switches, k, phase):
    while phase + 1 < switches.size and k >= switches[phase + 1]:
        phase += 1
    return phase


@njit
def rk4_regressor(ws, table, states, torques, robot, plants, switches, y1, y2, ddq, start, stop):
    """Continuous RK4, regressor plan: per stage 2 regressors on ``robot``, ABA on the plant.

    ``robot``: [model, data] addresses; ``plants`` (phases, 2): the plant's per payload phase,
    entered at the steps ``switches``; ``y1``, ``y2``, ``ddq``: scratch, kept across calls.
    """
    q, dq, _, v1, v2, a, effort = _addresses(ws)
    model, data = robot[0], robot[1]
    y1p, y2p, out = y1.ctypes.data, y2.ctypes.data, ddq.ctypes.data
    phase = _phase(switches, start, 0)
    for k in range(start, stop):
        phase = _phase(switches, k, phase)
        pm, pd = plants[phase, 0], plants[phase, 1]
        if not rk4_step(ws, table, ddq, states, torques, k):
            return k - 1
        for stage in range(4):
            if stage > 0:
                rk4_pre(ws, table, ddq, k, stage)
            regressor(model, data, q, v1, a, y1p)
            regressor(model, data, q, v2, a, y2p)
            rk4_post_regressor(ws, y1, y2, stage)
            aba(pm, pd, q, dq, effort, out)
    return -1


@njit
def rk4_body(ws, table, states, torques, robot, plants, switches, joint, t1, a1, t2, a2, jac, ddq, start, stop):
    """Continuous RK4, one adapted body: per stage 2 RNEA + 2 body regressors + the Jacobian."""
    q, dq, _, v1, v2, a, effort = _addresses(ws)
    model, data = robot[0], robot[1]
    t1p, a1p, t2p, a2p, jp, out = t1.ctypes.data, a1.ctypes.data, t2.ctypes.data, a2.ctypes.data, jac.ctypes.data, ddq.ctypes.data
    phase = _phase(switches, start, 0)
    for k in range(start, stop):
        phase = _phase(switches, k, phase)
        pm, pd = plants[phase, 0], plants[phase, 1]
        if not rk4_step(ws, table, ddq, states, torques, k):
            return k - 1
        for stage in range(4):
            if stage > 0:
                rk4_pre(ws, table, ddq, k, stage)
            rnea(model, data, q, v1, a, t1p)
            body_regressor(model, data, joint, a1p)
            rnea(model, data, q, v2, a, t2p)
            body_regressor(model, data, joint, a2p)
            joint_jacobian(model, data, q, joint, jp)
            rk4_post_body(ws, t1, a1, t2, a2, jac, stage)
            aba(pm, pd, q, dq, effort, out)
    return -1


@njit
def rk4_known(ws, table, states, torques, robot, plants, switches, t1, t2, ddq, start, stop):
    """Continuous RK4, computed torque on a fixed model: per stage 2 RNEA, ABA on the plant."""
    q, dq, _, v1, v2, a, effort = _addresses(ws)
    model, data = robot[0], robot[1]
    t1p, t2p, out = t1.ctypes.data, t2.ctypes.data, ddq.ctypes.data
    phase = _phase(switches, start, 0)
    for k in range(start, stop):
        phase = _phase(switches, k, phase)
        pm, pd = plants[phase, 0], plants[phase, 1]
        if not rk4_step(ws, table, ddq, states, torques, k):
            return k - 1
        for stage in range(4):
            if stage > 0:
                rk4_pre(ws, table, ddq, k, stage)
            rnea(model, data, q, v1, a, t1p)
            rnea(model, data, q, v2, a, t2p)
            rk4_post_known(ws, t1, t2, stage)
            aba(pm, pd, q, dq, effort, out)
    return -1


@njit
def _plant_stages(ws, plants, phase, q, dq, effort, ddq):
    """The plant's four RK4 stages under the held torque (stage 0 already prepared)."""
    pm, pd, out = plants[phase, 0], plants[phase, 1], ddq.ctypes.data
    aba(pm, pd, q, dq, effort, out)
    plant_pre(ws, ddq, 1)
    aba(pm, pd, q, dq, effort, out)
    plant_pre(ws, ddq, 2)
    aba(pm, pd, q, dq, effort, out)
    plant_pre(ws, ddq, 3)
    aba(pm, pd, q, dq, effort, out)


@njit
def sampled_regressor_loop(ws, table, states, torques, commands, noise_q, noise_dq, noise_tau, robot, plants,
                           switches, y1, y2, ddq, control_steps, start, stop):
    """Sampled control (ZOH, Euler adaptation), regressor plan, plant on RK4."""
    q, dq, mq, v1, v2, a, effort = _addresses(ws)
    model, data = robot[0], robot[1]
    y1p, y2p = y1.ctypes.data, y2.ctypes.data
    phase = _phase(switches, start, 0)
    for k in range(start, stop):
        phase = _phase(switches, k, phase)
        sample = k % control_steps == 0
        if not sampled_step(ws, table, ddq, states, torques, commands, noise_q, noise_dq, k, sample):
            return k - 1
        if sample:
            regressor(model, data, mq, v1, a, y1p)
            regressor(model, data, mq, v2, a, y2p)
            sampled_regressor(ws, y1, y2, noise_tau, k // control_steps)
        _plant_stages(ws, plants, phase, q, dq, effort, ddq)
    return -1


@njit
def sampled_body_loop(ws, table, states, torques, commands, noise_q, noise_dq, noise_tau, robot, plants, switches,
                      joint, t1, a1, t2, a2, jac, ddq, control_steps, start, stop):
    """Sampled control, one adapted body."""
    q, dq, mq, v1, v2, a, effort = _addresses(ws)
    model, data = robot[0], robot[1]
    t1p, a1p, t2p, a2p, jp = t1.ctypes.data, a1.ctypes.data, t2.ctypes.data, a2.ctypes.data, jac.ctypes.data
    phase = _phase(switches, start, 0)
    for k in range(start, stop):
        phase = _phase(switches, k, phase)
        sample = k % control_steps == 0
        if not sampled_step(ws, table, ddq, states, torques, commands, noise_q, noise_dq, k, sample):
            return k - 1
        if sample:
            rnea(model, data, mq, v1, a, t1p)
            body_regressor(model, data, joint, a1p)
            rnea(model, data, mq, v2, a, t2p)
            body_regressor(model, data, joint, a2p)
            joint_jacobian(model, data, mq, joint, jp)
            sampled_body(ws, t1, a1, t2, a2, jac, noise_tau, k // control_steps)
        _plant_stages(ws, plants, phase, q, dq, effort, ddq)
    return -1


KERNELS = {
    "rk4_regressor": rk4_regressor,
    "rk4_body": rk4_body,
    "rk4_known": rk4_known,
    "sampled_regressor": sampled_regressor_loop,
    "sampled_body": sampled_body_loop,
}
