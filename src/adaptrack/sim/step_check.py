r"""Is the integration step fine enough for the closed loop that is actually simulated, along the run?

RK4 applied to :math:`\dot x = \lambda x` multiplies the state by
:math:`R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24`, :math:`z = \lambda\,dt`, per step: it is stable
iff :math:`|R(z)| \le 1` (on the negative real axis: :math:`dt|\lambda| \le 2.785`). The
:math:`\lambda` that matter are the eigenvalues of the linearized closed loop
:math:`\dot x = f(x)`, :math:`x = [q, \dot q]`, of the *plant* (its mass matrix with the
payloads of each phase, its joint damping) under the *controller* (its gains and its model,
whatever that is), obtained by central differences of the simulated right-hand side itself.

They change along the run: the inertia with the configuration, the payload with the phase, and
an adaptive controller's model with its estimates (on the book's two-link arm the fastest mode
is 1.3-1.5x faster along the trajectory than at the start, and with :math:`\Lambda = 5000` the
mode :math:`-\Lambda` appears only once the estimates approach the truth). So the modes are
evaluated at the initial state and at :data:`SAMPLES` instants of the desired trajectory spread
over every payload phase (the state on the trajectory, the phase's plant), each with the
controller's initial states and, for an adaptive controller, again with its estimates at the
phase's truth (where adaptation is headed). A step at which RK4 is unstable for a damped mode
at any of them is refused, with the step that works (:attr:`StepReport.suggested_dt`).

Accuracy is not judged here by a fixed :math:`dt|\lambda|`: a stiff but damped fast mode
costs nothing when its amplitude is small. A scenario run measures it instead (the
step-doubling estimate of :mod:`adaptrack.sim.accuracy`, against the tracking error, after the
run); the stiffness warning (:math:`dt|\lambda| > 0.5`) is given only where no such estimate
follows (``warn=True``: the Python API, ``outputs.diagnostics: false``, the MuJoCo plant).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from adaptrack.control.gains import RK4_ACCURACY_LIMIT, StiffnessWarning
from adaptrack.errors import StiffnessError

__all__ = [
    "SAMPLES",
    "STABILITY_MARGIN",
    "StepReport",
    "check_closed_loop_step",
    "closed_loop_modes",
    "rk4_amplification",
    "suggest_step",
]

#: Instants of the desired trajectory at which the closed loop is linearized (spread over the run,
#: at least 4 per payload phase), besides the initial state.
SAMPLES = 32
#: The suggested step keeps every sampled mode within this fraction of RK4's stability limit
#: (the linearization is taken on the desired trajectory, the run is near it, not on it).
STABILITY_MARGIN = 0.6


def rk4_amplification(z: np.ndarray | complex) -> np.ndarray | float:
    r""":math:`|R(z)|`, RK4's growth factor per step for the mode :math:`\dot x = \lambda x`, :math:`z = \lambda dt`."""
    z = np.asarray(z, dtype=complex)
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def closed_loop_modes(controller, plant_dynamics, q, dq, q_d, dq_d, ddq_d, state=None) -> np.ndarray:
    r"""Eigenvalues [1/s] of :math:`\partial f/\partial x` at :math:`x = [q, \dot q]`, shape (2 nv,).

    :math:`f(x) = [\dot q,\ \mathrm{FD}_{plant}(q, \dot q, \tau_{controller}(q, \dot q))]`, the
    controller's internal states held; central differences with a relative step of 1e-6.

    Args:
        controller: A :class:`~adaptrack.control.Controller` (in the right payload phase).
        plant_dynamics: The plant's :class:`~adaptrack.model.regressor.Dynamics` of the phase.
        q, dq: State [rad], [rad/s], shape (nv,).
        q_d, dq_d, ddq_d: Desired motion at that instant, shape (nv,).
        state: The controller's internal state, shape (n_states,) (default: its initial one).
    """
    nv = q.size
    state = controller.initial_state() if state is None else state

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
    r"""The step check of one controller on one plant, along the run.

    Attributes:
        dt: The step [s].
        mode: The fastest damped closed-loop mode :math:`\lambda` [1/s] (complex).
        phase: Payload phase where it occurs.
        ratio: :math:`dt\,|\lambda|`.
        growth: :math:`\max |R(\lambda dt)|` over the damped modes of every sampled instant (> 1:
            RK4 unstable).
        stable_dt: Largest step [s] at which RK4 is stable for every sampled damped mode.
        accurate_dt: Step [s] with :math:`dt|\lambda| = 0.5` for the fastest mode.
        time: Instant [s] of the desired trajectory where the fastest mode occurs.
        at_truth: Whether it occurs with the adaptive controller's estimates at the truth.
        suggested_dt: A step that works [s]: the largest of 1, 2, 5 x 10^k within
            :data:`STABILITY_MARGIN` of :attr:`stable_dt` (``inf`` when nothing limits it).
        instants: How many instants (and controller states) were linearized.
    """

    dt: float
    mode: complex
    phase: int
    ratio: float
    growth: float
    stable_dt: float
    accurate_dt: float
    time: float = 0.0
    at_truth: bool = False
    suggested_dt: float = math.inf
    instants: int = 1

    @property
    def stable(self) -> bool:
        """Whether RK4 is stable at :attr:`dt` for every damped mode."""
        return self.growth <= 1.0 + 1e-12

    def describe(self, context: str = "") -> str:
        """The message naming the fastest mode, where it occurs and the step that fixes it."""
        prefix = f"{context}: " if context else ""
        lam = self.mode
        mode = f"{lam.real:.4g}{lam.imag:+.4g}i 1/s" if abs(lam.imag) > 1e-9 * abs(lam) else f"{lam.real:.4g} 1/s"
        where = [f"t = {self.time:.3g} s"]
        if self.phase:
            where.append(f"payload phase {self.phase}")
        if self.at_truth:
            where.append("estimates at the truth")
        head = (
            f"{prefix}fastest closed-loop mode lambda = {mode} along the run ({', '.join(where)}), "
            f"dt * |lambda| = {_ratio(self.ratio, RK4_ACCURACY_LIMIT)}"
        )
        if not self.stable:
            return (
                f"{head}: RK4 is unstable at dt = {self.dt:g} s (growth {self.growth:.3g} per step) and the run "
                f"would diverge; use dt <= {self.suggested_dt:g} s (stability needs dt < {self.stable_dt:.3g} s), "
                "or lower the gains"
            )
        return (
            f"{head} > {RK4_ACCURACY_LIMIT}: the closed loop is stiff for RK4 at this step and no accuracy "
            f"estimate follows; results may lose accuracy; use dt <= {self.accurate_dt:.3g} s"
        )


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


def suggest_step(stable_dt: float, margin: float = STABILITY_MARGIN) -> float:
    """The largest of 1, 2, 5 x 10^k [s] that is at most ``margin`` times ``stable_dt`` (``inf`` for ``inf``)."""
    if not math.isfinite(stable_dt):
        return math.inf
    limit = margin * stable_dt
    exponent = math.floor(math.log10(limit))
    for k in (exponent, exponent - 1):
        for mantissa in (5.0, 2.0, 1.0):
            candidate = float(f"{mantissa}e{k}")
            if candidate <= limit * (1 + 1e-12):
                return candidate
    return limit


def _instants(plant, dt: float, duration: float | None, samples: int) -> list[tuple[float, int]]:
    """``(t, phase)`` of the desired trajectory to linearize at: spread over each payload phase."""
    if duration is None:
        return [(0.0, index) for index in range(len(plant.dynamics))]
    starts = [step * dt for step in plant.phase_steps]
    out = []
    for index, t0 in enumerate(starts):
        t1 = starts[index + 1] if index + 1 < len(starts) else duration
        if t1 <= t0:
            continue
        count = max(4, int(round(samples * (t1 - t0) / duration)))
        out += [(t0 + (k + 0.5) * (t1 - t0) / count, index) for k in range(count)]
        out.append((t0, index))  # the event itself: the new plant under the old estimates
    return out


def _truth_state(controller, plant, phase: int, initial: np.ndarray) -> np.ndarray | None:
    """The adaptive controller's state with its estimates at the phase's truth (``None``: not adaptive)."""
    param = getattr(controller, "parameterization", None)
    if param is None or not getattr(controller, "n_states", 0) or phase >= len(getattr(plant, "theta", ())):
        return None
    theta = np.asarray(plant.theta[phase], dtype=float)
    if theta.shape != (param.space.size,):
        return None
    state = np.array(initial, dtype=float)
    state[: param.size] = param.from_full(theta)
    return state


def check_closed_loop_step(
    dt: float,
    controller,
    plant,
    trajectory,
    q0,
    dq0,
    *,
    duration: float | None = None,
    samples: int = SAMPLES,
    warn: bool = True,
    context: str = "",
) -> StepReport:
    r"""Check ``dt`` against the closed loop's fastest modes along the run; refuse (or warn).

    Args:
        dt: Integration step [s].
        controller: The controller.
        plant: The :class:`~adaptrack.sim.simulation.Plant` (one model per payload phase).
        trajectory: Desired motion.
        q0, dq0: Initial state, shape (nv,).
        duration: The run's length [s]: the trajectory is sampled over it (``None``: every
            phase at the initial state only).
        samples: Instants of the trajectory to linearize at (at least 4 per phase).
        warn: Warn when :math:`dt|\lambda| > 0.5` for the fastest mode (``False`` when an
            accuracy estimate of the run follows, which judges accuracy instead).
        context: Prefix of the messages (e.g. the controller's name).

    Returns:
        The :class:`StepReport` of the fastest mode over the instants, phases and states.

    Raises:
        StiffnessError: RK4 unstable for a damped mode somewhere along the run (the run would
            diverge), naming the step that works.

    Warns:
        StiffnessWarning: ``warn`` and :math:`dt|\lambda| > 0.5` for the fastest mode.
    """
    q0, dq0 = np.asarray(q0, float), np.asarray(dq0, float)
    points = [(0.0, 0, q0, dq0)]
    for t, phase in _instants(plant, dt, duration, samples):
        q_d, dq_d, _ = trajectory.evaluate(t)
        points.append((t, phase, np.asarray(q_d, float), np.asarray(dq_d, float)))
    initial = controller.initial_state_at(q0, dq0)
    worst: tuple | None = None
    damped_all = []
    count = 0
    try:
        for t, phase, q, dq in points:
            controller.enter_phase(phase)
            q_d, dq_d, ddq_d = trajectory.evaluate(t)
            truth = _truth_state(controller, plant, phase, initial)
            for at_truth, state in ((False, initial), (True, truth)):
                if state is None:
                    continue
                count += 1
                modes = closed_loop_modes(controller, plant.dynamics[phase], q, dq, q_d, dq_d, ddq_d, state)
                if not np.all(np.isfinite(modes)):
                    continue
                # Modes the controller leaves undamped (or unstable) are not the step's doing.
                damped = modes[modes.real < -1e-9 * max(1.0, float(np.max(np.abs(modes))))]
                damped_all.append(damped)
                if damped.size:
                    fastest = damped[np.argmax(np.abs(damped))]
                    if worst is None or abs(fastest) > abs(worst[0]):
                        worst = (fastest, phase, t, at_truth)
    finally:
        controller.enter_phase(0)
    if worst is None:
        return StepReport(dt, 0j, 0, 0.0, 1.0, math.inf, math.inf, instants=count)
    damped = np.concatenate(damped_all)
    lam, phase, t, at_truth = worst
    stable_dt = _stable_dt(damped, dt)
    report = StepReport(
        dt=float(dt),
        mode=complex(lam),
        phase=phase,
        ratio=float(dt * abs(lam)),
        growth=float(np.max(rk4_amplification(damped * dt))),
        stable_dt=stable_dt,
        accurate_dt=RK4_ACCURACY_LIMIT / abs(lam),
        time=float(t),
        at_truth=bool(at_truth),
        suggested_dt=suggest_step(stable_dt),
        instants=count,
    )
    if not report.stable:
        raise StiffnessError(report.describe(context))
    if warn and report.ratio > RK4_ACCURACY_LIMIT:
        warnings.warn(report.describe(context), StiffnessWarning, stacklevel=2)
    return report
