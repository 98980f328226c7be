r"""The controller's sample in C++ for a plant that steps itself: the native stepper of the MuJoCo loop.

:func:`~adaptrack.engines.stepped.stepped_loop` calls its controller once per control sample;
with the Python step API (:class:`~adaptrack.control.step.StepController`) that sample is some
60-100 µs of NumPy on a 7-DOF arm (the regressor's arithmetic, the desired motion, the checks),
several times MuJoCo's own step. :class:`NativeStepper` does the same sample in one call of the
native bridge (``adaptrack_sample`` in ``_native.cpp``: ``slotine_li_sample`` and
``euler_update`` of ``adaptrack/controller.hpp``, the code of the native engine's sampled loop)
on the controller's compiled workspace (:func:`~adaptrack.engines.compiled.workspace_for`).

It keeps :class:`StepController`'s semantics with ``adaptation_integrator="euler"``: the torque
from the current estimates, then the estimates advanced by explicit Euler over :math:`T_c`; the
same input contract (a non-finite ``q`` or ``dq``, a non-finite torque or new estimates raise
:class:`~adaptrack.errors.InvalidParameter` and change nothing), the same timing attributes. Its
results equal the Python step API's to rounding (``tests/engines/test_native_step.py``: 1e-12
relative over whole runs). It applies to what the plain native loops hold (:func:`refusal`):
Slotine–Li with the plain gradient law (the ``body``, ``columns`` and ``basis`` plans) and the
fixed-model baseline (``known``); anything else keeps the Python step API.

In the stepped loop the desired motion comes from :meth:`NativeStepper.step_at` (grid point
``k``), sampled in chunks by the trajectory's vectorized :meth:`~adaptrack.control.trajectories.Trajectory.sample`
(the same doubles as one :meth:`evaluate` per sample: the trajectories guarantee it).
"""

from __future__ import annotations

import time as _time
from typing import Any

import numpy as np

from adaptrack.control.step import Stepper, checked_rate, checked_time, first_bad
from adaptrack.engines.compiled import refusal as compiled_refusal, workspace_for
from adaptrack.errors import InvalidParameter

__all__ = ["NativeStepper", "refusal"]

#: Control samples of desired motion sampled at once by :meth:`NativeStepper.step_at`.
CHUNK_SAMPLES = 2048


def refusal(controller, adaptation_integrator: str = "euler") -> str | None:
    """Why :class:`NativeStepper` cannot sample ``controller`` (``None``: it can).

    The plain native loops' controllers (:func:`adaptrack.engines.compiled.refusal`), the
    estimates integrated by Euler, on a model whose configuration is its velocity's size.
    """
    reason = compiled_refusal(controller)
    if reason is not None:
        return reason
    if adaptation_integrator != "euler":
        return f"the native sample integrates the estimates with Euler only, not {adaptation_integrator}"
    model = controller.dynamics.model
    if model.nq != model.nv:
        return "joints whose configuration is not their velocity's size (nq != nv)"
    return None


class NativeStepper(Stepper):
    r"""A controller sampled at ``control_rate`` by the native bridge: :class:`StepController`'s API.

    Args:
        controller: A controller :func:`refusal` accepts.
        trajectory: Desired motion (a :class:`~adaptrack.control.trajectories.Trajectory`).
        control_rate: :math:`f_c` [Hz]; the Euler update covers :math:`T_c = 1/f_c`.
        bridge: The loaded native bridge (:func:`adaptrack.engines.native.bridge`).
        timing: Record the time of every call (as :class:`StepController`).

    Attributes:
        state: The estimates, shape (n_states,) (advanced in place by each call).
        first_call_time, worst_call_time, total_call_time, call_count: As :class:`StepController`'s.
    """

    adaptation_integrator = "euler"
    controller: Any
    trajectory: Any
    nv: int
    control_rate: float
    period: float
    timing: bool
    state: np.ndarray
    _q: np.ndarray
    _dq: np.ndarray
    _tau: np.ndarray
    _row: np.ndarray
    _table: np.ndarray
    _first: int
    _span: int
    _grid: tuple[float, int]
    _table_at: int
    _row_bytes: int
    _start_pending: bool
    _bridge: Any
    _addresses: tuple[int, int, int, int]
    _phi: int
    _tau_at: int
    _row_at: int
    _workspace: Any
    _sampler: Any

    def __init__(self, controller, trajectory, control_rate: float, bridge, *, timing: bool = True):
        rate = checked_rate(control_rate)
        reason = refusal(controller)
        if reason is not None:
            raise InvalidParameter(f"the native stepper does not apply: {reason}")
        nv = controller.gains.Lambda.shape[0]
        if trajectory.nv != nv:
            raise InvalidParameter(f"trajectory has {trajectory.nv} joints, the controller {nv}")
        self.controller, self.trajectory, self.nv = controller, trajectory, nv
        self.control_rate = rate
        self.period = 1.0 / self.control_rate
        self.timing = bool(timing)
        workspace = workspace_for(controller)
        self._workspace = workspace  # (keeps the model, data and workspace alive with the handle)
        self._bridge = bridge
        self._robot = bridge.models([(workspace.model, workspace.data)])
        joint = -1 if workspace.joint is None else int(workspace.joint)
        self._sampler = bridge.sampler(self._robot, int(workspace.plan), joint)
        self.state = np.zeros(controller.n_states)
        self._q, self._dq, self._tau = np.zeros(nv), np.zeros(nv), np.zeros(nv)
        self._row = np.zeros(3 * nv)  # the desired motion of one step() call
        self._table = np.zeros((0, 3 * nv))  # step_at's chunk of desired rows: from grid point _first,
        self._first, self._span, self._grid = 0, 0, (0.0, 1)  # _span grid points, (dt, control steps)
        self._table_at, self._row_bytes = 0, 0
        address = lambda a: a.ctypes.data  # noqa: E731
        self._addresses = (address(workspace.ws.array), self._sampler, address(self._q), address(self._dq))
        self._phi, self._tau_at, self._row_at = address(self.state), address(self._tau), address(self._row)
        self.reset()

    def __del__(self):
        sampler = getattr(self, "_sampler", None)
        if sampler:
            self._bridge.free_sampler(sampler)
            self._sampler = None

    # -- StepController's API ----------------------------------------------------------------------

    def step(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """One control sample at time ``t``: :meth:`StepController.step <adaptrack.control.step.StepController.step>`.

        Returns:
            The commanded torque [N m], shape (nv,) (a new array); the estimates advanced.

        Raises:
            InvalidParameter: As :class:`StepController` (nothing is changed).
        """
        started = _time.perf_counter() if self.timing else 0.0
        t = checked_time(t)
        self._load(q, dq)
        nv, row = self.nv, self._row
        q_d, dq_d, ddq_d = self.trajectory.evaluate(t)
        row[:nv], row[nv : 2 * nv], row[2 * nv :] = q_d, dq_d, ddq_d
        return self._sample(t, self._row_at, started)

    def step_at(self, k: int, dt: float, control_steps: int, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """:meth:`step` at ``t = k dt`` of a loop on a grid of ``dt`` controlled every ``control_steps`` steps.

        The desired motion of the next :data:`CHUNK_SAMPLES` samples is sampled at once (the
        trajectory's vectorized ``sample`` at ``k dt``: the same doubles as ``evaluate``).
        ``q`` and ``dq`` must be float64 arrays of shape (nv,) (the loop's own).
        """
        started = _time.perf_counter() if self.timing else 0.0
        self._q[...] = q
        self._dq[...] = dq
        offset = k - self._first
        if not (0 <= offset < self._span and offset % control_steps == 0 and self._grid == (dt, control_steps)):
            self._refill(k, dt, control_steps)
            offset = 0
        return self._sample(k * dt, self._table_at + (offset // control_steps) * self._row_bytes, started)

    def _refill(self, k: int, dt: float, control_steps: int) -> None:
        """The desired rows of the :data:`CHUNK_SAMPLES` samples from grid point ``k`` (``step_at``'s chunk)."""
        times = np.arange(k, k + CHUNK_SAMPLES * control_steps, control_steps) * dt
        self._table = np.ascontiguousarray(np.hstack(self.trajectory.sample(times)))
        self._table_at, self._row_bytes = self._table.ctypes.data, self._table.strides[0]
        self._first, self._span, self._grid = k, CHUNK_SAMPLES * control_steps, (dt, control_steps)

    def _load(self, q, dq) -> None:
        """``q``, ``dq`` into the bridge's input arrays, or :class:`InvalidParameter` naming what is wrong."""
        for name, value, target in (("q", q, self._q), ("dq", dq, self._dq)):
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
            target[...] = array

    def _sample(self, t: float, desired: int, started: float) -> np.ndarray:
        """The bridge's sample on the loaded inputs and the desired row at address ``desired``."""
        if self._start_pending:  # the first call: the start is known now
            self._start_pending = False
            if self.state.size:
                self.state[...] = self.controller.initial_state_at(self._q, self._dq)
        ws, sampler, q, dq = self._addresses
        code = self._bridge.sample_at(ws, sampler, q, dq, desired, self.period, self._phi, self._tau_at)
        if code:
            self.raise_code(code, t)
        return self._timed(started, self._tau.copy())

    @property
    def workspace(self):
        """The controller's compiled workspace (:class:`~adaptrack.engines.compiled.CompiledGradient`)."""
        return self._workspace

    @property
    def sampler(self) -> int:
        """The bridge's handle of the controller's Pinocchio plan (:meth:`Bridge.sampler`)."""
        return self._sampler

    def raise_code(self, code: int, t: float):
        """Raise the :class:`StepController` error of a bridge code (1 input, 2 torque, 3 estimates) at ``t``."""
        if code == 1:
            for name, array in (("q", self._q), ("dq", self._dq)):
                if not np.all(np.isfinite(array)):
                    raise InvalidParameter(
                        f"step: {name} must be finite, got {first_bad(array)}; nothing was changed "
                        "(the estimates are as they were)"
                    )
            raise InvalidParameter(
                f"step(t={t!r}): the measured q or dq is not finite; nothing was changed "
                "(the estimates are as they were)"
            )
        if code == 2:
            raise InvalidParameter(
                f"step(t={t!r}): the torque is not finite ({first_bad(self._tau)}) for finite inputs "
                "(a state or gain too large); the estimates were not changed"
            )
        raise InvalidParameter(f"step(t={t!r}): the new estimates are not finite; they were not changed")
