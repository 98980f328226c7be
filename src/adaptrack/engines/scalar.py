r"""The 1-DOF closed form of the ``native`` engine (the lesson's link): no Pinocchio call per step.

With one joint, :math:`M` is constant and :math:`C = 0`, so the Slotine–Li regressor row is
:math:`\ddot q_r A + \cos q\,U + \sin q\,W + \dot q B + C_0` and the plant
:math:`\ddot q = (\tau - b\dot q - g_c\cos q - g_s\sin q - g_0)/M`. The coefficients are read
off Pinocchio once and checked at random states (relative 1e-12); when the check fails the
plan does not apply. Applies to the gradient law with a diagonal gain on the ideal continuous
loop, on a plant without Coulomb friction. The loop is the bridge's ``adaptrack_scalar_loop``
(C++); the torque at the last sample is evaluated here once more, in the same order.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, cast

import numpy as np

from adaptrack.engines.base import Divergence, LoopOutcome, Problem

if TYPE_CHECKING:
    from adaptrack.control import SlotineLi

__all__ = ["ScalarModel", "scalar_model"]


class ScalarModel:
    """The coefficients of the closed form (see the module notes) for one problem."""

    def __init__(self, rows, known_terms, plants, lam, kd, neg_gamma):
        self.rows, self.known_terms, self.plants = rows, known_terms, plants
        self.lam, self.kd, self.neg_gamma = lam, kd, neg_gamma

    def run(self, problem: Problem, bridge, progress=None) -> LoopOutcome:
        """The ideal continuous RK4 loop of the 1-DOF closed form.

        Args:
            problem: The run.
            bridge: The loaded native bridge (:func:`adaptrack.engines.native.bridge`), whose C++
                loop runs the steps.
            progress: ``progress(done, total)`` now and then.
        """
        rows, known_terms, plants, lam, kd = self.rows, self.known_terms, self.plants, self.lam, self.kd
        n, dt = problem.n_samples, problem.dt
        q_d, dq_d, ddq_d = problem.desired(0, n)  # one joint: 48 bytes per sample for the closed form
        mq_d, mdq_d, mddq_d = problem.desired_midpoints(0, n - 1)
        desired = np.zeros((6, n))
        desired[:3] = np.vstack([q_d[:, 0], dq_d[:, 0], ddq_d[:, 0]])
        desired[3:, : n - 1] = np.vstack([mq_d[:, 0], mdq_d[:, 0], mddq_d[:, 0]])
        x = problem.initial_state().astype(float)
        states = np.empty((n, x.size))
        states[0] = x
        taus = np.zeros(n)
        args = (
            np.array(rows, float).reshape(5, -1),
            np.array(known_terms, float),
            np.array(plants, float),
            np.array(problem.plant.phase_steps, dtype=np.int64),
            np.array([lam, kd, *self.neg_gamma, dt], float),
            desired,
        )
        loop = bridge.scalar
        chunk = max(1, (n - 1) // 20) if progress is not None else n - 1
        for start in range(0, n - 1, chunk):
            stop = min(n - 1, start + chunk)
            bad = loop(x, *args, states, taus, start, stop)
            if bad >= 0:
                return LoopOutcome(
                    states, taus[:, None], None, Divergence(bad, states[bad + 1].copy(), taus[bad : bad + 1].copy())
                )
            if progress is not None:
                progress(stop - 1, n - 1)
        # The torque at the last sample: the same closed form, evaluated once more in Python.
        (ra, ru, rw, rb, rc), (ka, ku, kw, kb, kc) = rows, known_terms
        q, dq, phi = x[0], x[1], x[2:]
        ddq_r = ddq_d[-1, 0] - lam * (dq - dq_d[-1, 0])
        c, sn = math.cos(q), math.sin(q)
        tau = ddq_r * ka + c * ku + sn * kw + dq * kb + kc
        tau += sum((ddq_r * ra[i] + c * ru[i] + sn * rw[i] + dq * rb[i] + rc[i]) * phi[i] for i in range(phi.size))
        tau -= kd * ((dq - dq_d[-1, 0]) + lam * (q - q_d[-1, 0]))
        taus[-1] = tau
        if not math.isfinite(tau):
            return LoopOutcome(states, taus[:, None], None, Divergence(n - 1, states[-1].copy(), taus[-1:].copy()))
        if progress is not None:
            progress(n - 1, n - 1)
        return LoopOutcome(states, taus[:, None])


def scalar_model(problem: Problem) -> ScalarModel | None:
    """The closed form's coefficients, or ``None`` when it does not apply (see the module notes).

    The caller has checked that the compiled loops accept the controller (gradient law, plain).
    """
    controller = cast("SlotineLi", problem.controller)  # when the form is slotine_li (checked next)
    declared = controller.declaration
    if problem.nv != 1 or problem.sampled or not problem.ideal or declared.form != "slotine_li":
        return None
    assert declared.law is not None  # an adaptive form declares its law
    gain = declared.law.gain
    if gain is None or np.count_nonzero(gain - np.diag(np.diag(gain))) != 0:
        return None
    dyn, param = controller.dynamics, controller.parameterization
    reg = lambda *a: dyn.slotine_li_regressor(*(np.array([v], float) for v in a))[0].copy()  # noqa: E731
    y0, yh, yp = reg(0.0, 0, 0, 0), reg(0.5 * math.pi, 0, 0, 0), reg(math.pi, 0, 0, 0)
    U, C0 = 0.5 * (y0 - yp), 0.5 * (y0 + yp)
    W = yh - C0
    A, B = reg(0.0, 0, 0, 1.0) - y0, reg(0.0, 1.0, 0, 0) - y0
    rng = np.random.default_rng(12345)
    for q, dq, dqr, ddqr in rng.normal(scale=2.0, size=(6, 4)):
        model = ddqr * A + math.cos(q) * U + math.sin(q) * W + dq * B + C0
        exact = reg(q, dq, dqr, ddqr)
        if not np.allclose(model, exact, rtol=0.0, atol=1e-12 * max(1.0, float(np.max(np.abs(exact))))):
            return None
    P, known = param.basis, param.known
    rows = tuple(tuple(float(c) for c in v @ P) for v in (A, U, W, B, C0))
    known_terms = tuple(float(v @ known) for v in (A, U, W, B, C0))
    plants = []
    for pdyn in problem.plant.dynamics:
        if pdyn.coulomb is not None:
            return None
        one = lambda q, dq, tau: float(pdyn.forward_dynamics(np.array([q]), np.array([dq]), np.array([tau]))[0])  # noqa: E731, B023
        mass = float(pdyn.mass_matrix(np.zeros(1))[0, 0])
        g = [float(pdyn.gravity(np.array([v]))[0]) for v in (0.0, 0.5 * math.pi, math.pi)]
        gc, g0 = 0.5 * (g[0] - g[2]), 0.5 * (g[0] + g[2])
        gs, damping = g[1] - g0, float(pdyn.damping[0])
        for q, dq, tau in rng.normal(scale=2.0, size=(6, 3)):
            model = (tau - damping * dq - (gc * math.cos(q) + gs * math.sin(q) + g0)) / mass
            exact = one(q, dq, tau)
            if abs(model - exact) > 1e-12 * max(1.0, abs(exact), abs(tau) / mass):
                return None
        plants.append((1.0 / mass, damping, gc, gs, g0))
    gains = controller.gains
    neg_gamma = tuple(float(v) for v in -np.diag(gain))
    return ScalarModel(rows, known_terms, plants, float(gains.Lambda[0, 0]), float(gains.K_D[0, 0]), neg_gamma)
