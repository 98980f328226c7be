"""The closed loop of a plant that integrates itself, the controller sampled through its step API.

The MuJoCo plant is one such plant (:mod:`adaptrack.engines.mujoco_`); any plant with the
:class:`SteppedPlant` interface runs in the same loop, so a new one needs its plant and an
engine whose ``run`` calls :func:`stepped_loop` (:mod:`adaptrack.engines.plants`).

Given the native bridge, a controller of the plain native loops is sampled in C++
(:class:`~adaptrack.engines.native_step.NativeStepper`), and a plant that also offers
``native_io()`` (the MuJoCo plant: its step function and arrays' addresses) is stepped from
C++ too: the whole loop is then ``adaptrack_stepped_loop`` (:func:`_native_loop`), the same
arithmetic with no Python per step. Otherwise the loop below, in Python.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Protocol

import numpy as np

from adaptrack.engines.base import Divergence, LoopOutcome, Problem

__all__ = ["SteppedPlant", "run_stepped", "step_timing", "stepped_loop"]


class SteppedPlant(Protocol):
    """A plant that integrates itself, stepped by :func:`stepped_loop`.

    Attributes:
        engine: The engine that runs it; label: how messages name it ("MuJoCo's").
        timestep: Its integration step [s] (a whole number of them per logged step).
        q, dq: The current joint positions and velocities, shape (nv,).
    """

    engine: str
    label: str
    timestep: float
    q: np.ndarray
    dq: np.ndarray

    def reset(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Start from ``q``, ``dq`` in payload phase 0."""

    def set_phase(self, index: int) -> None:
        """Enter payload phase ``index`` (the state carries over)."""

    def set_torque(self, tau: np.ndarray) -> None:
        """Hold the motor command ``tau`` [N m] until the next call."""

    def applied_torque(self, tau: np.ndarray) -> np.ndarray:
        """The torque the joints receive for the command ``tau`` (after the plant's own clipping)."""

    def step(self, count: int = 1) -> None:
        """Integrate ``count`` of its own steps."""


def stepped_loop(problem, plant, trajectory, control_rate: float, progress=None, bridge=None):
    r"""The closed loop on a plant that steps itself (MuJoCo's), written as a robot driver would write it.

    Every ``problem.control_steps`` logged steps of ``problem.dt``: read the (noisy) state,
    ``tau = ctrl.step(t, q, dq)`` (:class:`~adaptrack.control.step.StepController`), apply the
    (noisy) torque to the motors, let the plant run ``dt / timestep`` steps per logged step with the
    command held (MuJoCo's step, or any :class:`SteppedPlant`'s). The logged estimates are held
    between samples, as the sampled simulation logs
    them.

    Args:
        problem: The run (attributes as :class:`adaptrack.engines.base.Problem`: ``controller``,
            ``dt``, ``n_samples``, ``q0``, ``dq0``, ``control_steps``, ``adaptation_integrator``,
            ``noise``, ``bound``) plus ``phase_steps`` (logged step of each payload phase start).
        plant: A :class:`SteppedPlant` (e.g. the MuJoCo plant); its phases are those of ``phase_steps``.
        trajectory: Desired motion, evaluated by the step API at each sample time.
        control_rate: f_c [Hz].
        progress: ``progress(done, total)`` now and then.
        bridge: The native bridge: the controller's sample in C++
            (:class:`~adaptrack.engines.native_step.NativeStepper`, the desired motion sampled in
            chunks), for a controller :func:`adaptrack.engines.native_step.refusal` accepts;
            ``None``: the Python step API.

    Returns:
        ``(states, torques, commands, bad)``: logged ``[q, dq, estimates]`` (n, 2 nv + n_states),
        applied and commanded torques (n, nv), and the step at which the state left the bound
        (-1: none).
    """
    controller = problem.controller
    nv, n, dt, m = len(problem.q0), problem.n_samples, problem.dt, problem.control_steps
    substeps = int(round(dt / plant.timestep))
    noise_q, noise_dq, noise_tau = problem.noise
    bound = problem.bound if problem.bound is not None else math.inf
    if bridge is not None:
        from adaptrack.engines.native_step import NativeStepper

        ctrl = NativeStepper(controller, trajectory, control_rate, bridge)
        step_at = ctrl.step_at
    else:
        ctrl = controller.stepper(trajectory, control_rate, adaptation_integrator=problem.adaptation_integrator)
        step_at = None
    problem.step_controller = ctrl  # the caller reads its timing
    ctrl.reset(controller.initial_state_at(problem.q0, problem.dq0))  # filters consistent with the start
    plant.reset(problem.q0, problem.dq0)
    size = controller.n_states
    states = np.empty((n, 2 * nv + size))
    torques = np.empty((n, nv))
    commands = np.empty((n, nv))
    x = states[0]
    x[:nv], x[nv : 2 * nv], x[2 * nv :] = problem.q0, problem.dq0, ctrl.state
    held = ctrl.state.copy()
    phase_steps = list(problem.phase_steps[1:]) + [n + 1]
    phase = 0
    controller.enter_phase(0)  # a controller on the true model follows the plant's payload phase
    if step_at is not None and getattr(plant, "native_io", None) is not None and plant.native_io() is not None:
        logs = (states, torques, commands)
        return _native_loop(problem, plant, trajectory, ctrl, bridge, logs, held, bound, substeps, progress)
    tau_cmd = np.zeros(nv)
    tau_app = np.zeros(nv)
    report_every = max(1, n // 200)
    for k in range(n):
        while k >= phase_steps[phase]:
            phase += 1
            plant.set_phase(phase)
            controller.enter_phase(phase)
        if k % m == 0:
            i = k // m
            q, dq = x[:nv], x[nv : 2 * nv]  # the state logged at k: the plant's (read once per step)
            if noise_q is not None:
                q = q + noise_q[i]
            if noise_dq is not None:
                dq = dq + noise_dq[i]
            tau_cmd = ctrl.step(k * dt, q, dq) if step_at is None else step_at(k, dt, m, q, dq)
            tau_app = tau_cmd * noise_tau[i] if noise_tau is not None else tau_cmd
            plant.set_torque(tau_app)
            tau_app = plant.applied_torque(tau_app)
            if not np.abs(tau_cmd).max() <= bound:  # (NaN fails too)
                torques[k], commands[k] = tau_app, tau_cmd
                return states, torques, commands, k
        torques[k], commands[k] = tau_app, tau_cmd
        if k == n - 1:
            break
        plant.step(substeps)
        if (k + 1) % m == 0:
            held = ctrl.state.copy()
        x = states[k + 1]
        x[:nv], x[nv : 2 * nv], x[2 * nv :] = plant.q, plant.dq, held
        if not np.abs(x).max() <= bound:  # (NaN fails too)
            return states, torques, commands, k
        if progress is not None and k % report_every == 0:
            progress(k, n - 1)
    if progress is not None:
        progress(n - 1, n - 1)
    return states, torques, commands, -1


#: Steps per call of the C++ stepped loop (:func:`_native_loop`; with progress, about 50 calls per run).
NATIVE_CHUNK_STEPS = 4000


def _native_loop(problem, plant, trajectory, ctrl, bridge, logs, held, bound, substeps, progress):
    """:func:`stepped_loop`'s loop in C++ (``adaptrack_stepped_loop``): the plant's own step function called from there.

    For a plant with ``native_io()`` (the MuJoCo plant: ``mj_step`` and its arrays' addresses)
    and the native stepper ``ctrl``; the same arithmetic as the Python loop, in chunks of
    :data:`NATIVE_CHUNK_STEPS` steps (with ``progress``, about 50 chunks, a report after each)
    that end at the payload phase switches (made in Python: the plant's
    :meth:`~SteppedPlant.set_phase`); the desired motion of each chunk's samples sampled at
    once. ``ctrl``'s timing is the C++ sample's (clock reads around each sample).
    """
    states, torques, commands = logs
    controller = problem.controller
    nv, n, dt, m = len(problem.q0), problem.n_samples, problem.dt, problem.control_steps
    noise = tuple(None if a is None else np.ascontiguousarray(a, dtype=np.float64) for a in problem.noise)
    phase_steps = list(problem.phase_steps[1:]) + [n + 1]
    phase = 0
    timing = np.zeros(4)
    carried = (ctrl.state, held, np.zeros(nv), np.zeros(nv), timing)
    chunk = NATIVE_CHUNK_STEPS if progress is None else min(NATIVE_CHUNK_STEPS, max(m, (n - 1) // 50))
    k = 0
    while k < n:
        while k >= phase_steps[phase]:
            phase += 1
            plant.set_phase(phase)
            controller.enter_phase(phase)
        io = plant.native_io()
        stop = min(n, phase_steps[phase], k + chunk)
        first = -(-k // m) * m  # the chunk's first control instant
        times = np.arange(first, stop, m) * dt
        table = np.ascontiguousarray(np.hstack(trajectory.sample(times))) if times.size else np.zeros((1, 3 * nv))
        status, failed = bridge.stepped(
            ctrl.workspace.ws.array,
            ctrl.sampler,
            io,
            table,
            first,
            logs,
            noise,
            m,
            substeps,
            ctrl.period,
            bound,
            carried,
            k,
            stop,
        )
        ctrl.call_count, ctrl.first_call_time, ctrl.total_call_time, ctrl.worst_call_time = (
            int(timing[0]),
            float(timing[1]),
            float(timing[2]),
            float(timing[3]),
        )
        if status <= -2:
            ctrl.raise_code(-2 - status, failed * dt)
        if status >= 0:
            return states, torques, commands, status
        k = stop
        if progress is not None:
            progress(k - 1, n - 1)
    return states, torques, commands, -1


def step_timing(ctrl) -> dict:
    """Timing of a :class:`~adaptrack.control.step.StepController`'s calls [us] (for summaries)."""
    return {
        "calls": ctrl.call_count,
        "first_us": 1e6 * ctrl.first_call_time,
        "mean_us": 1e6 * ctrl.mean_call_time,
        "worst_us": 1e6 * ctrl.worst_call_time,
    }


def run_stepped(problem: Problem, progress=None, bridge=None) -> LoopOutcome:
    """An engine's ``run`` for ``problem.external_plant`` (a :class:`SteppedPlant`): :func:`stepped_loop`.

    ``bridge``: the native bridge for the controller's sample in C++ (see :func:`stepped_loop`), or ``None``.
    """
    run = SimpleNamespace(
        controller=problem.controller,
        dt=problem.dt,
        n_samples=problem.n_samples,
        q0=problem.q0,
        dq0=problem.dq0,
        control_steps=problem.control_steps,
        adaptation_integrator=problem.adaptation_integrator,
        noise=problem.noise,
        bound=problem.bound,
        phase_steps=problem.plant.phase_steps,
    )
    rate = problem.control_rate
    if rate is None:  # a stepped plant always runs the controller sampled (its plant model's bind checks it)
        raise ValueError("a stepped plant needs the sampled mode's control rate")
    plant, trajectory = problem.external_plant, problem.trajectory
    states, torques, commands, bad = stepped_loop(run, plant, trajectory, rate, progress, bridge)
    info = {"step_timing": step_timing(run.step_controller)}
    if bad >= 0:
        n = problem.n_samples
        divergence = Divergence(bad, states[min(bad + 1, n - 1)].copy(), commands[bad].copy(), problem.bound)
        return LoopOutcome(states, torques, commands, divergence, info)
    return LoopOutcome(states, torques, commands, None, info)
