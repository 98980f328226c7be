r"""Is the integration step fine enough for the closed loop that is actually simulated?

RK4 applied to :math:`\dot x = \lambda x` multiplies the state by
:math:`R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`, :math:`z = \lambda\,dt`, per step: it is stable
iff :math:`|R(z)| \le 1` (on the negative real axis: :math:`dt|\lambda| \le 2.785`) and accurate
when :math:`dt|\lambda| \lesssim 0.5`. The :math:`\lambda` that matter are the eigenvalues of the
linearized closed loop :math:`\dot x = f(x)`, :math:`x = [q, \dot q]`, of the *plant* (its mass
matrix with the payloads of each phase, its joint damping) under the *controller* (its gains and
its model, whatever that is), here obtained by central differences of the simulated right-hand
side itself at the initial state, the controller's internal states (estimates) held.

This replaces a check on :math:`\lambda_{\max}(\hat M^{-1}K_D, \Lambda)` of the nominal URDF,
which ignored the payloads, the plant's damping and the controller's actual law.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from adaptrack.control.gains import RK4_ACCURACY_LIMIT, StiffnessWarning
from adaptrack.errors import StiffnessError

__all__ = ["StepReport", "check_closed_loop_step", "closed_loop_modes", "rk4_amplification"]


def rk4_amplification(z: np.ndarray | complex) -> np.ndarray | float:
    r""":math:`|R(z)|`, RK4's growth factor per step for the mode :math:`\dot x = \lambda x`, :math:`z = \lambda dt`."""
    z = np.asarray(z, dtype=complex)
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def closed_loop_modes(controller, plant_dynamics, q, dq, q_d, dq_d, ddq_d) -> np.ndarray:
    r"""Eigenvalues [1/s] of :math:`\partial f/\partial x` at :math:`x = [q, \dot q]`, shape (2 nv,).

    :math:`f(x) = [\dot q,\ \mathrm{FD}_{plant}(q, \dot q, \tau_{controller}(q, \dot q))]`, the
    controller's internal states held at their initial values; central differences with a
    relative step of 1e-6.

    Args:
        controller: A :class:`~adaptrack.control.Controller` (in the right payload phase).
        plant_dynamics: The plant's :class:`~adaptrack.model.regressor.Dynamics` of the phase.
        q, dq: State [rad], [rad/s], shape (nv,).
        q_d, dq_d, ddq_d: Desired motion at that instant, shape (nv,).
    """
    nv = q.size
    state = controller.initial_state()

    def rhs(x):
        tau, _ = controller.evaluate(x[:nv], x[nv:], q_d, dq_d, ddq_d, state)
        return np.concatenate([x[nv:], plant_dynamics.forward_dynamics(x[:nv], x[nv:], tau)])

    x0 = np.concatenate([q, dq]).astype(float)
    jac = np.empty((2 * nv, 2 * nv))
    for i in range(2 * nv):
        h = 1e-6 * max(1.0, abs(x0[i]))
        step = np.zeros(2 * nv)
        step[i] = h
        jac[:, i] = (rhs(x0 + step) - rhs(x0 - step)) / (2 * h)
    return np.linalg.eigvals(jac)


@dataclass(frozen=True)
class StepReport:
    r"""The step check of one controller on one plant.

    Attributes:
        dt: The step [s].
        mode: The fastest closed-loop mode :math:`\lambda` [1/s] (complex).
        phase: Payload phase where it occurs.
        ratio: :math:`dt\,|\lambda|`.
        growth: :math:`\max |R(\lambda dt)|` over the damped modes (> 1: RK4 unstable).
        stable_dt: Largest step [s] at which RK4 is stable for every damped mode.
        accurate_dt: Step [s] with :math:`dt|\lambda| = 0.5` for the fastest mode.
    """

    dt: float
    mode: complex
    phase: int
    ratio: float
    growth: float
    stable_dt: float
    accurate_dt: float

    @property
    def stable(self) -> bool:
        """Whether RK4 is stable at :attr:`dt` for every damped mode."""
        return self.growth <= 1.0 + 1e-12

    def describe(self, context: str = "") -> str:
        """The message naming the fastest mode and the step that fixes it."""
        prefix = f"{context}: " if context else ""
        lam = self.mode
        mode = f"{lam.real:.4g}{lam.imag:+.4g}i 1/s" if abs(lam.imag) > 1e-9 * abs(lam) else f"{lam.real:.4g} 1/s"
        where = f" (payload phase {self.phase})" if self.phase else ""
        head = (f"{prefix}fastest closed-loop mode lambda = {mode}{where}, "
                f"dt * |lambda| = {_ratio(self.ratio, RK4_ACCURACY_LIMIT)}")
        if not self.stable:
            return (f"{head}: RK4 is unstable at dt = {self.dt:g} s (growth {self.growth:.3g} per step); "
                    f"use dt <= {self.accurate_dt:.3g} s for accuracy (stability needs dt < {self.stable_dt:.3g} s), "
                    "or lower K_D")
        return (f"{head} > {RK4_ACCURACY_LIMIT}: the closed loop is stiff for RK4 at this step, results lose "
                f"accuracy; use dt <= {self.accurate_dt:.3g} s")


def _ratio(value: float, limit: float) -> str:
    """``value`` with enough digits not to print as ``limit`` (never "0.5 > 0.5")."""
    for digits in range(3, 10):
        text = f"{value:.{digits}g}"
        if float(text) != limit or value == limit:
            return text
    return repr(value)


def _stable_dt(modes: np.ndarray, dt: float) -> float:
    """Largest step with |R(lambda dt)| <= 1 for every damped mode (bisection on [0, 10 dt])."""
    if modes.size == 0:
        return math.inf
    lo, hi = 0.0, dt
    while np.all(rk4_amplification(modes * hi) <= 1.0 + 1e-12):
        lo, hi = hi, 2 * hi
        if hi > 1e6 * dt:
            return math.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.all(rk4_amplification(modes * mid) <= 1.0 + 1e-12):
            lo = mid
        else:
            hi = mid
    return lo


def check_closed_loop_step(dt: float, controller, plant, trajectory, q0, dq0, *, context: str = "") -> StepReport:
    r"""Check ``dt`` against every payload phase's closed loop at the initial state; warn or refuse.

    Args:
        dt: Integration step [s].
        controller: The controller.
        plant: The :class:`~adaptrack.sim.simulation.Plant` (one model per payload phase).
        trajectory: Desired motion (evaluated at t = 0).
        q0, dq0: Initial state, shape (nv,).
        context: Prefix of the messages (e.g. the controller's name).

    Returns:
        The :class:`StepReport` of the fastest mode over the phases.

    Raises:
        StiffnessError: RK4 unstable for a damped mode of some phase.

    Warns:
        StiffnessWarning: :math:`dt|\lambda| > 0.5` for the fastest mode.
    """
    q_d, dq_d, ddq_d = trajectory.evaluate(0.0)
    q0, dq0 = np.asarray(q0, float), np.asarray(dq0, float)
    worst: tuple | None = None
    damped_all = []
    try:
        for index, dynamics in enumerate(plant.dynamics):
            controller.enter_phase(index)
            modes = closed_loop_modes(controller, dynamics, q0, dq0, q_d, dq_d, ddq_d)
            # Modes the controller leaves undamped (or unstable) are not the step's doing.
            damped = modes[modes.real < -1e-9 * max(1.0, float(np.max(np.abs(modes))))]
            damped_all.append(damped)
            if damped.size:
                fastest = damped[np.argmax(np.abs(damped))]
                if worst is None or abs(fastest) > abs(worst[0]):
                    worst = (fastest, index)
    finally:
        controller.enter_phase(0)
    if worst is None:
        return StepReport(dt, 0j, 0, 0.0, 1.0, math.inf, math.inf)
    damped = np.concatenate(damped_all)
    lam, phase = worst
    report = StepReport(
        dt=float(dt), mode=complex(lam), phase=phase, ratio=float(dt * abs(lam)),
        growth=float(np.max(rk4_amplification(damped * dt))), stable_dt=_stable_dt(damped, dt),
        accurate_dt=RK4_ACCURACY_LIMIT / abs(lam),
    )
    if not report.stable:
        raise StiffnessError(report.describe(context))
    if report.ratio > RK4_ACCURACY_LIMIT:
        warnings.warn(report.describe(context), StiffnessWarning, stacklevel=2)
    return report
