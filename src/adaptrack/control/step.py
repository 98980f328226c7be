r"""The controller one sample at a time: the API a robot loop (or a foreign simulator) calls.

.. code-block:: python

    ctrl = controller.stepper(trajectory, control_rate=1000.0)
    for each sample:  tau = ctrl.step(t, q, dq)

At each call the controller reads the measured state and the desired motion at ``t``, returns
the torque to hold for one sample period :math:`T_c = 1/f_c` (zero-order hold), and advances
its own states (the estimates :math:`\hat\phi` and a law's internal states) over :math:`T_c`
with the measurements frozen — by explicit Euler (what a real controller does, default) or
RK4. This is the digital controller of the sampled simulation (``mode="sampled"``) exactly:
:class:`SampledController` is the one implementation of the per-sample update, and the
sampled simulation calls it too, so a plain Python loop of :meth:`StepController.step` gives
its results bit for bit.
"""

from __future__ import annotations

import math
import numbers
import time as _time
from typing import TYPE_CHECKING

import numpy as np

from adaptrack.errors import InvalidParameter

if TYPE_CHECKING:
    from adaptrack.control.base import Controller
    from adaptrack.control.trajectories import Trajectory

__all__ = ["SampledController", "StepController", "Stepper", "checked_rate", "checked_time", "first_bad"]


def checked_rate(control_rate: float) -> float:
    """``control_rate`` [Hz] as a float, or :class:`InvalidParameter` (a finite number > 0, not a bool)."""
    if not (
        isinstance(control_rate, numbers.Real)
        and not isinstance(control_rate, (bool, np.bool_))
        and math.isfinite(control_rate)
        and control_rate > 0
    ):  # (a bool is not a rate)
        raise InvalidParameter(f"control_rate must be > 0 Hz, got {control_rate!r} (a finite number, not a bool)")
    return float(control_rate)


def checked_time(t: float) -> float:
    """A sample's ``t`` [s] as a float, or :class:`InvalidParameter` (a finite real number, not a bool)."""
    kind = type(t)
    if not (
        kind is float or kind is int or (isinstance(t, numbers.Real) and not isinstance(t, (bool, np.bool_)))
    ) or not math.isfinite(t):
        raise InvalidParameter(f"step: t must be a finite number of seconds, got {t!r}; nothing was changed")
    return float(t)


class Stepper:
    """What every stepper of a controller shares: its state's reset, its estimates and its call timing.

    A stepper sets ``controller``, ``timing`` and ``state`` (shape (n_states,), kept in place:
    a compiled stepper holds its address), then calls :meth:`reset`; each call of its ``step``
    ends with :meth:`_timed`.

    Attributes:
        first_call_time: Time of the first call [s] (it may load compiled kernels).
        worst_call_time: The longest call after the first [s].
        total_call_time, call_count: Their sum and the number of calls.
    """

    controller: Controller
    timing: bool
    state: np.ndarray

    def reset(self, state: np.ndarray | None = None) -> None:
        """Back to the initial estimates (or ``state``, shape (n_states,)); the timing restarts.

        Without ``state``, the law's start-dependent states (the composite law's filters) are set
        at the first call from the measured state then (``controller.initial_state_at``).
        """
        initial = self.controller.initial_state() if state is None else np.asarray(state, dtype=float)
        if initial.shape != self.state.shape:
            raise InvalidParameter(f"state: expected shape {self.state.shape}, got {initial.shape}")
        if not np.all(np.isfinite(initial)):
            raise InvalidParameter(f"state: must be finite, got {first_bad(initial)}")
        self.state[...] = initial
        self._start_pending = state is None
        self.first_call_time = 0.0
        self.worst_call_time = 0.0
        self.total_call_time = 0.0
        self.call_count = 0

    @property
    def estimates(self) -> np.ndarray:
        r"""The adapted parameters :math:`\hat\phi` now, shape (p,) (a copy; empty for fixed controllers)."""
        return self.state[: len(self.controller.parameter_names)].copy()

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of :attr:`estimates`."""
        return self.controller.parameter_names

    @property
    def mean_call_time(self) -> float:
        """Mean time of the calls after the first [s] (0 before the second)."""
        return self.total_call_time / (self.call_count - 1) if self.call_count > 1 else 0.0

    def _timed(self, started: float, tau: np.ndarray) -> np.ndarray:
        """``tau``, the call (begun at ``started``, :func:`time.perf_counter`) counted when timing."""
        if self.timing:
            elapsed = _time.perf_counter() - started
            self.call_count += 1
            if self.call_count == 1:  # may load or compile kernels: reported on its own
                self.first_call_time = elapsed
                return tau
            self.total_call_time += elapsed
            if elapsed > self.worst_call_time:
                self.worst_call_time = elapsed
        return tau


class SampledController:
    r"""The per-sample update of a digital controller (one implementation for every loop).

    At a sample the controller computes :math:`\tau` from its current states, then integrates
    the states over the period :math:`T_c` with the measurement and desired motion frozen —
    explicit Euler or RK4 — into :attr:`pending`; the caller makes them current at the next
    sample (the sampled simulation logs the held states until then).

    Args:
        controller: The controller.
        period: :math:`T_c` [s].
        integrator: ``"euler"`` or ``"rk4"``.

    Attributes:
        tau_command: The last commanded torque [N m], shape (nv,) (reused by the next call).
        pending: The states at the next sample, shape (n_states,).
    """

    def __init__(self, controller: Controller, period: float, integrator: str = "euler"):
        if integrator not in ("euler", "rk4"):
            raise InvalidParameter(f"adaptation_integrator must be 'euler' or 'rk4', got {integrator!r}")
        self.controller = controller
        self.period = float(period)
        self.integrator = integrator
        nv = controller.gains.Lambda.shape[0]
        size = controller.n_states
        self.tau_command = np.empty(nv)
        self.pending = np.empty(size)
        self._rate, self._r2, self._r3, self._r4, self._stage = (np.empty(size) for _ in range(5))
        self._tau_scratch = np.empty(nv)

    def update(self, q, dq, q_d, dq_d, ddq_d, state, integrate: bool = True) -> np.ndarray:
        """Torque [N m] for the measured ``q``, ``dq`` (shape (nv,)); the next states into :attr:`pending`.

        Args:
            q, dq: Measured joint positions [rad] and velocities [rad/s].
            q_d, dq_d, ddq_d: Desired motion at the sample.
            state: The controller's states now, shape (n_states,) (not modified).
            integrate: Also integrate the states over the period (``False`` at the last sample).

        Returns:
            The commanded torque (:attr:`tau_command`, reused by the next call).
        """
        evaluate_into, period = self.controller.evaluate_into, self.period
        rate, tau = self._rate, self.tau_command
        evaluate_into(q, dq, q_d, dq_d, ddq_d, state, tau, rate)
        if not integrate or state.size == 0:
            return tau
        if self.integrator == "euler":
            np.add(state, period * rate, out=self.pending)
            return tau
        stage, scratch, r2, r3, r4 = self._stage, self._tau_scratch, self._r2, self._r3, self._r4
        np.add(state, 0.5 * period * rate, out=stage)
        evaluate_into(q, dq, q_d, dq_d, ddq_d, stage, scratch, r2)
        np.add(state, 0.5 * period * r2, out=stage)
        evaluate_into(q, dq, q_d, dq_d, ddq_d, stage, scratch, r3)
        np.add(state, period * r3, out=stage)
        evaluate_into(q, dq, q_d, dq_d, ddq_d, stage, scratch, r4)
        self.pending[...] = state + (period / 6.0) * (rate + 2.0 * r2 + 2.0 * r3 + r4)
        return tau


class StepController(Stepper):
    r"""A controller sampled at ``control_rate`` with its states advanced by itself.

    Args:
        controller: Any :class:`~adaptrack.control.Controller` (adaptive or fixed).
        trajectory: Desired motion :math:`q_d(t)` (a :class:`~adaptrack.control.trajectories.Trajectory`).
        control_rate: :math:`f_c` [Hz]; the state update covers :math:`T_c = 1/f_c`.
        adaptation_integrator: ``"euler"`` (default) or ``"rk4"`` over :math:`T_c`.
        timing: Record the time of every call (:attr:`first_call_time`, :attr:`worst_call_time`,
            :attr:`mean_call_time`, :attr:`call_count`); two clock reads per call.

    Attributes:
        state: The controller's internal state, shape (n_states,) (estimates first).
        first_call_time: Time of the first :meth:`step` call [s] (it may load compiled kernels).
        worst_call_time: The longest :meth:`step` call after the first [s].
    """

    controller: Controller
    trajectory: Trajectory
    control_rate: float
    _digital: SampledController
    adaptation_integrator: str
    timing: bool
    nv: int
    state: np.ndarray

    def __init__(
        self,
        controller: Controller,
        trajectory,
        control_rate: float,
        *,
        adaptation_integrator: str = "euler",
        timing: bool = True,
    ):
        rate = checked_rate(control_rate)
        nv = controller.gains.Lambda.shape[0]
        if trajectory.nv != nv:
            raise InvalidParameter(f"trajectory has {trajectory.nv} joints, the controller {nv}")
        self.controller = controller
        self.trajectory = trajectory
        self.control_rate = rate
        self._digital = SampledController(controller, 1.0 / self.control_rate, adaptation_integrator)
        self.adaptation_integrator = adaptation_integrator
        self.timing = bool(timing)
        self.nv = nv
        self.state = np.empty(controller.n_states)
        self.reset()

    @property
    def period(self) -> float:
        """:math:`T_c` [s] of the state update (a loop on a grid sets it to its own ``m dt``)."""
        return self._digital.period

    @period.setter
    def period(self, value: float) -> None:
        self._digital.period = float(value)

    def step(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """One control sample: the torque to hold until the next one.

        The input contract: ``t`` a finite real number, ``q`` and ``dq`` real arrays of shape
        (nv,) with finite entries. Anything else (a NaN or infinite sample from a sensor, a
        wrong length) raises :class:`~adaptrack.errors.InvalidParameter` naming the argument,
        and the call changes nothing: the estimates, the internal states and the timing stay
        as they were, so a bad sample never poisons later steps (hold the last torque, or
        stop, as the robot requires). Likewise, when finite inputs give a torque or new states
        that are not finite (an overflow), the call raises and the states are not advanced.

        Args:
            t: Time [s] of the sample (the desired motion is evaluated there).
            q: Measured joint positions [rad], shape (nv,).
            dq: Measured joint velocities [rad/s], shape (nv,).

        Returns:
            The commanded torque [N m], shape (nv,) (a new array). The controller's states have
            been advanced by :attr:`period`: the new estimates act from the next call on.

        Raises:
            InvalidParameter: An input outside the contract, or a non-finite result (nothing
                is changed).
        """
        started = _time.perf_counter() if self.timing else 0.0
        t, q, dq = self._checked(t, q, dq)
        if self._start_pending:  # the first call: the start is known now (filters consistent with it)
            self._start_pending = False
            if self.state.size:
                self.state[...] = self.controller.initial_state_at(q, dq)
        q_d, dq_d, ddq_d = self.trajectory.evaluate(t)
        tau = self._digital.update(q, dq, q_d, dq_d, ddq_d, self.state)
        if not _all_finite(tau):
            raise InvalidParameter(
                f"step(t={t!r}): the torque is not finite ({first_bad(tau)}) for finite inputs "
                "(a state or gain too large); the estimates were not changed"
            )
        if self.state.size:
            pending = self._digital.pending
            if not _all_finite(pending):
                raise InvalidParameter(
                    f"step(t={t!r}): the new estimates are not finite ({first_bad(pending)}); they were not changed"
                )
            self.state[...] = pending
        return self._timed(started, tau.copy())

    def _checked(self, t, q, dq) -> tuple[float, np.ndarray, np.ndarray]:
        """The inputs of :meth:`step` as floats, or :class:`InvalidParameter` naming what breaks the contract."""
        t = checked_time(t)
        arrays = []
        for name, value in (("q", q), ("dq", dq)):
            if type(value) is np.ndarray and value.dtype == np.float64:  # the usual case: no conversion
                array = value
            else:
                try:
                    array = np.asarray(value, dtype=float)
                except (TypeError, ValueError):
                    raise InvalidParameter(
                        f"step: {name} must be {self.nv} real numbers, got {value!r}; nothing was changed"
                    ) from None
            if array.shape != (self.nv,):
                raise InvalidParameter(
                    f"step: {name}: expected shape ({self.nv},), got {array.shape}; nothing was changed"
                )
            if not _all_finite(array):
                raise InvalidParameter(
                    f"step: {name} must be finite, got {first_bad(array)}; nothing was changed "
                    "(the estimates are as they were)"
                )
            arrays.append(array)
        return t, arrays[0], arrays[1]

    def update(self, q, dq, q_d, dq_d, ddq_d) -> np.ndarray:
        """:meth:`step` with the desired motion given (no trajectory evaluation, no timing).

        :meth:`SampledController.update`, then the pending states made current.

        Returns:
            The torque [N m], shape (nv,): the controller's own buffer, overwritten next call.
        """
        if self._start_pending:  # the first call: the start is known now
            self._start_pending = False
            if self.state.size:
                self.state[...] = self.controller.initial_state_at(q, dq)
        tau = self._digital.update(q, dq, q_d, dq_d, ddq_d, self.state)
        if self.state.size:
            self.state[...] = self._digital.pending
        return tau


def _all_finite(values: np.ndarray) -> bool:
    """Whether every entry is finite: a finite sum proves it (one reduction), else each is checked."""
    total = float(values.sum())
    return total - total == 0.0 or bool(np.isfinite(values).all())


def first_bad(values: np.ndarray) -> str:
    """``[i] = nan`` for the first entry of ``values`` that is not finite."""
    flat = np.asarray(values, dtype=float).ravel()
    bad = np.flatnonzero(~np.isfinite(flat))
    return f"[{bad[0]}] = {flat[bad[0]]}" if bad.size else "all finite"
