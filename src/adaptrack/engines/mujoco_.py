"""The ``mujoco`` engine: the plant integrated by MuJoCo, the controller through its step API.

The MuJoCo plant (:mod:`adaptrack.engines.mujoco_plant`, built from the same URDF) is another plant,
not another way of integrating the Pinocchio one, so this engine applies exactly to the
problems that carry one (``Simulation(..., mujoco=settings)``, ``plant.engine: mujoco``), and
the other engines refuse those. The loop is :func:`mujoco_loop`: a robot
driver's loop of :meth:`StepController.step` at the control rate.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from adaptrack.engines.base import Divergence, Engine, LoopOutcome, Plan, Problem
from adaptrack.errors import InvalidParameter

__all__ = ["MujocoEngine", "mujoco_loop", "mujoco_plant_for", "step_timing"]


def mujoco_plant_for(sim, settings, coulomb):
    """Check ``settings`` against ``sim`` and build its MuJoCo plant: ``(settings, plant)``.

    Raises:
        InvalidParameter: The MuJoCo plant needs the sampled mode, no smoothed Coulomb term, a
            timestep dividing ``dt``, a ctrlrange to saturate at.
    """
    from adaptrack.engines.mujoco_plant import MujocoPlant

    if sim.mode != "sampled":
        raise InvalidParameter("the MuJoCo plant runs the controller sampled: mode must be 'sampled'")
    if coulomb is not None:
        raise InvalidParameter("coulomb is the Pinocchio plant's smoothed friction; MuJoCo's is frictionloss")
    ratio = sim.dt / settings.timestep
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        raise InvalidParameter(f"timestep {settings.timestep:g} s must divide the logging step dt = {sim.dt:g} s")
    if sim.saturation and not settings.ctrlrange:
        raise InvalidParameter("saturation: the MuJoCo plant clips at its ctrlrange, which is off")
    events = [step * sim.dt for step in sim.plant.phase_steps]
    if settings.armature is None and sim.plant.armature is not None:
        settings = replace(settings, armature=tuple(sim.plant.armature))
    return settings, MujocoPlant(sim.robot, sim.plant.payloads, settings, event_times=events)


def mujoco_loop(problem, plant, trajectory, control_rate: float, progress=None):
    r"""The closed loop on MuJoCo, written as a robot driver would write it.

    Every ``problem.control_steps`` logged steps of ``problem.dt``: read the (noisy) state,
    ``tau = ctrl.step(t, q, dq)`` (:class:`~adaptrack.control.step.StepController`), apply the
    (noisy) torque to the motors, let MuJoCo run ``dt / timestep`` steps per logged step with the
    command held. The logged estimates are held between samples, as the sampled simulation logs
    them.

    Args:
        problem: The run (attributes as :class:`adaptrack.engines.base.Problem`: ``controller``,
            ``dt``, ``n_samples``, ``q0``, ``dq0``, ``control_steps``, ``adaptation_integrator``,
            ``noise``, ``bound``) plus ``phase_steps`` (logged step of each payload phase start).
        plant: The MuJoCo plant; its phases are those of ``phase_steps``.
        trajectory: Desired motion, evaluated by the step API at each sample time.
        control_rate: f_c [Hz].
        progress: ``progress(done, total)`` now and then.

    Returns:
        ``(states, torques, commands, bad)``: logged ``[q, dq, estimates]`` (n, 2 nv + n_states),
        applied and commanded torques (n, nv), and the step at which the state left the bound
        (-1: none).
    """
    controller = problem.controller
    nv, n, dt, m = len(problem.q0), problem.n_samples, problem.dt, problem.control_steps
    substeps = int(round(dt / plant.settings.timestep))
    noise_q, noise_dq, noise_tau = problem.noise
    bound = problem.bound if problem.bound is not None else math.inf
    ctrl = controller.stepper(trajectory, control_rate, adaptation_integrator=problem.adaptation_integrator)
    problem.step_controller = ctrl  # the caller reads its timing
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
            q, dq = plant.q, plant.dq
            if noise_q is not None:
                q = q + noise_q[i]
            if noise_dq is not None:
                dq = dq + noise_dq[i]
            tau_cmd = ctrl.step(k * dt, q, dq)
            tau_app = tau_cmd * noise_tau[i] if noise_tau is not None else tau_cmd
            plant.set_torque(tau_app)
            tau_app = plant.applied_torque(tau_app)
            if not np.all(np.abs(tau_cmd) <= bound):
                torques[k], commands[k] = tau_app, tau_cmd
                return states, torques, commands, k
        torques[k], commands[k] = tau_app, tau_cmd
        if k == n - 1:
            break
        plant.step(substeps)
        if (k + 1) % m == 0:
            held = ctrl.state.copy()
        row = states[k + 1]
        row[:nv], row[nv : 2 * nv], row[2 * nv :] = plant.q, plant.dq, held
        if not np.all(np.abs(row) <= bound):
            return states, torques, commands, k
        if progress is not None and k % report_every == 0:
            progress(k, n - 1)
    if progress is not None:
        progress(n - 1, n - 1)
    return states, torques, commands, -1


def step_timing(ctrl) -> dict:
    """Timing of a :class:`~adaptrack.control.step.StepController`'s calls [us] (for summaries)."""
    return {"calls": ctrl.call_count, "first_us": 1e6 * ctrl.first_call_time, "mean_us": 1e6 * ctrl.mean_call_time,
            "worst_us": 1e6 * ctrl.worst_call_time}


class MujocoEngine(Engine):
    """MuJoCo's integrator on the MuJoCo plant; the controller sampled through its step API."""

    name = "mujoco"
    description = "the MuJoCo plant (plant.engine: mujoco), the controller through its step API"

    def unavailable(self) -> str | None:
        if importlib.util.find_spec("mujoco") is None:
            return "mujoco is not installed (pip install 'adaptrack[mujoco]')"
        return None

    def plan(self, problem: Problem) -> Plan | str:
        if problem.mujoco_plant is None:
            return "the plant is Pinocchio's (the MuJoCo plant is chosen by plant.engine: mujoco)"
        return Plan(self.name, "step_api", rank=0, note="MuJoCo steps the plant; StepController.step each sample")

    def run(self, problem: Problem, plan: Plan, progress=None) -> LoopOutcome:
        run = SimpleNamespace(
            controller=problem.controller, dt=problem.dt, n_samples=problem.n_samples, q0=problem.q0,
            dq0=problem.dq0, control_steps=problem.control_steps,
            adaptation_integrator=problem.adaptation_integrator, noise=problem.noise, bound=problem.bound,
            phase_steps=problem.plant.phase_steps,
        )
        rate = problem.control_rate
        assert rate is not None  # the MuJoCo plant runs sampled (mujoco_plant_for)
        states, torques, commands, bad = mujoco_loop(run, problem.mujoco_plant, problem.trajectory, rate, progress)
        info = {"step_timing": step_timing(run.step_controller)}
        if bad >= 0:
            n = problem.n_samples
            divergence = Divergence(bad, states[min(bad + 1, n - 1)].copy(), commands[bad].copy(), problem.bound)
            return LoopOutcome(states, torques, commands, divergence, info)
        return LoopOutcome(states, torques, commands, None, info)
