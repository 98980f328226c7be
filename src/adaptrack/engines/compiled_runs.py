"""The runs of the ``native`` engine: a problem through a compiled workspace and the bridge's C++ loops.

The workspace (:class:`~adaptrack.engines.compiled.CompiledGradient`, and the law workspace of
:class:`~adaptrack.engines.compiled_laws.GeneralLoop`) is built here in Python; the loops run in
C++ (``_native.cpp``, ``adaptrack/general_loop.hpp``). Which declarations they accept is
:func:`compiled_refusal`'s answer (the plain loops) and :func:`general_refusal`'s (the general
loop); what they return is the reference loops' :class:`~adaptrack.engines.base.LoopOutcome`,
the same arrays to rounding (the reference engine is the specification they are tested against).

**Chunks (the drivers' contract).** The desired motion is never built for the whole run: the
drivers (:meth:`CompiledGradient.run_rk4 <adaptrack.engines.compiled.CompiledGradient.run_rk4>`,
``run_sampled``, and the native loop) take ``desired(base, stop)``, the table of
:meth:`Problem.desired_table <adaptrack.engines.base.Problem.desired_table>` from grid point
``base`` to ``stop``, and ask for it one chunk at a time (:func:`adaptrack.engines.compiled.chunk_plan`,
:data:`~adaptrack.engines.base.CHUNK_STEPS` steps). Per chunk the kernels get *views* from
row ``base`` — ``states[base:]``, ``torques[base:]``, ``commands[base:]``, the noise rows from
``base // control_steps``, the phase switches minus ``base`` — and run the local steps
``start .. stop - 1`` (``start`` is 1 after the first chunk: that call closes the previous
chunk's last step, which reads no desired row, and opens its own; ``base`` is a multiple of
the control period, so control instants and noise indices are the same locally). The state
carries across chunks in the workspace (plant and controller states alike), so the results
are those of one call to the last bit. A new loop (e.g. a C++ one) keeps this contract:
a table for steps ``base .. stop`` and the state at ``base`` where the last chunk left it.
The general loop (:func:`run_compiled_general`, :func:`run_compiled_general_sampled`: modified
laws, the continuous realistic plant) keeps the same contract.
"""

from __future__ import annotations

import numpy as np

from adaptrack.engines.base import CHUNK_STEPS, Divergence, LoopOutcome, Problem
from adaptrack.engines.compiled import refusal, workspace_for
from adaptrack.engines.compiled_laws import general_loop_for, law_refusal
from adaptrack.engines.compiled_layout import Plan

__all__ = [
    "compiled_refusal",
    "general_refusal",
    "plan_name",
    "run_compiled_continuous",
    "run_compiled_general",
    "run_compiled_general_sampled",
    "run_compiled_sampled",
]


def compiled_refusal(problem: Problem) -> str | None:
    """Why the compiled loops cannot run ``problem`` (``None``: they can)."""
    if problem.external_plant is not None:
        return f"the plant is {problem.external_plant.label} (engine '{problem.external_plant.engine}')"
    reason = refusal(problem.controller)
    if reason is not None:
        return reason
    if problem.sampled:
        if problem.controller.declaration.form != "slotine_li":
            return "the compiled sampled loop is the adaptive controller's"
        if problem.adaptation_integrator != "euler":
            return "the compiled sampled loop integrates the estimates with Euler only"
    elif not problem.ideal:
        return "noise or saturation in the continuous mode (the compiled loop is the ideal one)"
    if problem.plant.uniform_friction() is None:
        return "the plant's joint friction changes between payload phases"
    return None


def general_refusal(problem: Problem) -> str | None:
    """Why the general loop (:mod:`adaptrack.engines.compiled_laws`) cannot run ``problem``.

    That loop holds what :func:`compiled_refusal` leaves out of the plain loops: the composite and
    physically consistent laws, the robust modifications but the physical-floor projection,
    saturation awareness, sensor / torque noise and saturation in the continuous mode, and all
    of these in the sampled mode with Euler adaptation.
    """
    if problem.external_plant is not None:
        return f"the plant is {problem.external_plant.label} (engine '{problem.external_plant.engine}')"
    reason = law_refusal(problem.controller)
    if reason is not None:
        return reason
    if problem.sampled and problem.adaptation_integrator != "euler":
        return "the compiled sampled loop integrates the controller's states with Euler only"
    if problem.plant.uniform_friction() is None:
        return "the plant's joint friction changes between payload phases"
    return None


def plan_name(problem: Problem) -> str:
    """The workspace's Pinocchio plan (:mod:`adaptrack.engines.compiled`).

    ``"known"``: computed torque (two RNEAs of the fixed model); ``"body"``: one adapted body
    (RNEA, body regressors, Jacobian); ``"columns"`` / ``"basis"``: two joint-torque regressors,
    the adapted parameters a column selection or a general basis.
    """
    plan = workspace_for(problem.controller).plan
    return {Plan.KNOWN: "known", Plan.BODY: "body", Plan.COLUMNS: "columns", Plan.BASIS: "basis"}[plan]


def _desired(problem: Problem, midpoints: bool):
    """``desired(base, stop)`` for the drivers: the problem's table from grid point ``base`` to ``stop``."""
    return lambda base, stop: problem.desired_table(base, stop, midpoints)


def _phases(problem: Problem):
    plant = problem.plant
    return [(step, dyn.model, dyn.data) for step, dyn in zip(plant.phase_steps, plant.dynamics)]


def run_compiled_continuous(problem: Problem, bridge, progress=None) -> LoopOutcome:
    """The ideal continuous RK4 loop on the workspace, in the bridge's C++ loop."""
    nv, n = problem.nv, problem.n_samples
    controller = problem.controller
    workspace = workspace_for(controller)
    friction = problem.plant.uniform_friction()
    assert friction is not None  # compiled_refusal: refused otherwise
    workspace.bind_plant(problem.dt, *friction)
    x0 = problem.initial_state()
    states = np.empty((n, x0.size))
    torques = np.empty((n, nv))
    states[0] = x0
    desired, phases = _desired(problem, True), _phases(problem)
    bad = workspace.run_rk4(bridge, x0, desired, states, torques, phases, progress, CHUNK_STEPS)
    if bad >= 0:
        return LoopOutcome(states, torques, None, Divergence(bad, states[bad + 1].copy(), torques[bad].copy()))
    x = states[-1]
    q_d, dq_d, ddq_d = problem.desired(n - 1, n)
    tau_last, _ = controller.evaluate(x[:nv], x[nv : 2 * nv], q_d[0], dq_d[0], ddq_d[0], x[2 * nv :])
    torques[-1] = tau_last
    if not np.isfinite(tau_last).all():
        return LoopOutcome(states, torques, None, Divergence(n - 1, x.copy(), tau_last.copy()))
    if progress is not None:
        progress(n - 1, n - 1)
    return LoopOutcome(states, torques)


def _sampled_start(problem: Problem):
    """A sampled run's workspace, bound, its initial state and its three logs (states from x0, torques, commands).

    Bound: plant friction, control period, torque limits, bound.
    """
    nv, n = problem.nv, problem.n_samples
    workspace = workspace_for(problem.controller)
    friction = problem.plant.uniform_friction()
    assert friction is not None  # compiled_refusal: refused otherwise
    workspace.bind_plant(problem.dt, *friction)
    workspace.bind_sampled(problem.control_steps * problem.dt, problem.torque_limits, problem.bound)
    x0 = problem.initial_state()
    states, torques, commands = np.empty((n, x0.size)), np.empty((n, nv)), np.empty((n, nv))
    states[0] = x0
    return workspace, x0, states, torques, commands


def run_compiled_sampled(problem: Problem, bridge, progress=None) -> LoopOutcome:
    """The sampled loop (ZOH, Euler adaptation) on the workspace; the reference sampled loop's arithmetic."""
    workspace, x0, states, torques, commands = _sampled_start(problem)
    bad = workspace.run_sampled(
        bridge,
        x0,
        _desired(problem, False),
        states,
        torques,
        commands,
        _phases(problem),
        problem.control_steps,
        problem.noise,
        progress,
        CHUNK_STEPS,
    )
    return _sampled_outcome(problem, bad, states, torques, commands, progress)


def run_compiled_general(problem: Problem, bridge, progress=None) -> LoopOutcome:
    """The general continuous loop: modified laws, realistic plant.

    :class:`~adaptrack.engines.compiled_laws.GeneralLoop` in the bridge's C++ loop (adaptrack/general_loop.hpp).
    """
    nv, n = problem.nv, problem.n_samples
    controller = problem.controller
    workspace = workspace_for(controller)
    friction = problem.plant.uniform_friction()
    assert friction is not None  # compiled_refusal: refused otherwise
    workspace.bind_plant(problem.dt, *friction)
    loop = general_loop_for(controller, workspace)
    loop.bind_realistic(problem.torque_limits, problem.bound)
    x0 = problem.initial_state()
    states, torques, commands = np.empty((n, x0.size)), np.empty((n, nv)), np.empty((n, nv))
    states[0] = x0
    bad = loop.run_rk4(
        bridge,
        x0,
        _desired(problem, True),
        states,
        torques,
        commands,
        _phases(problem),
        problem.noise,
        progress,
        CHUNK_STEPS,
    )
    logged = None if problem.ideal else commands
    if bad >= 0:
        return LoopOutcome(
            states, torques, logged, Divergence(bad, states[bad + 1].copy(), commands[bad].copy(), problem.bound)
        )
    last, x = n - 1, states[-1]
    noise_q, noise_dq, noise_tau = problem.noise
    mq = x[:nv] + noise_q[last] if noise_q is not None else x[:nv]
    mdq = x[nv : 2 * nv] + noise_dq[last] if noise_dq is not None else x[nv : 2 * nv]
    q_d, dq_d, ddq_d = problem.desired(last, last + 1)
    tau_cmd, _ = controller.evaluate(mq, mdq, q_d[0], dq_d[0], ddq_d[0], x[2 * nv :])
    tau_app = tau_cmd * noise_tau[last] if noise_tau is not None else tau_cmd.copy()
    if problem.torque_limits is not None:
        np.clip(tau_app, -problem.torque_limits, problem.torque_limits, out=tau_app)
    torques[last], commands[last] = tau_app, tau_cmd
    bound = np.inf if problem.bound is None else problem.bound
    if not np.all(np.isfinite(tau_cmd) & (np.abs(tau_cmd) <= bound)):
        return LoopOutcome(states, torques, logged, Divergence(last, x.copy(), tau_cmd.copy(), problem.bound))
    if progress is not None:
        progress(n - 1, n - 1)
    return LoopOutcome(states, torques, logged)


def run_compiled_general_sampled(problem: Problem, bridge, progress=None) -> LoopOutcome:
    """The general loop in the sampled mode (:meth:`~adaptrack.engines.compiled_laws.GeneralLoop.run_sampled`)."""
    workspace, x0, states, torques, commands = _sampled_start(problem)
    loop = general_loop_for(problem.controller, workspace)
    bad = loop.run_sampled(
        bridge,
        x0,
        _desired(problem, False),
        states,
        torques,
        commands,
        _phases(problem),
        problem.control_steps,
        problem.noise,
        progress,
        CHUNK_STEPS,
    )
    return _sampled_outcome(problem, bad, states, torques, commands, progress)


def _sampled_outcome(problem: Problem, bad: int, states, torques, commands, progress) -> LoopOutcome:
    """A compiled sampled loop's outcome: its divergence at step ``bad`` (``>= 0``), or the last sample's torque.

    The last sample is a control instant (its torque computed here, from the measurement and
    the held estimates) or lies between two (the held torque).
    """
    nv, n, m = problem.nv, problem.n_samples, problem.control_steps
    noise, limits, controller = problem.noise, problem.torque_limits, problem.controller
    if bad >= 0:
        return LoopOutcome(
            states, torques, commands, Divergence(bad, states[bad + 1].copy(), commands[bad].copy(), problem.bound)
        )
    last = n - 1
    x = states[-1]
    if last % m == 0:  # the last sample is a control instant: the torque there
        i = last // m
        mq = x[:nv] + (noise[0][i] if noise[0] is not None else 0.0)
        mdq = x[nv : 2 * nv] + (noise[1][i] if noise[1] is not None else 0.0)
        q_d, dq_d, ddq_d = problem.desired(last, last + 1)
        tau_cmd, _ = controller.evaluate(mq, mdq, q_d[0], dq_d[0], ddq_d[0], x[2 * nv :])
        tau_app = tau_cmd * noise[2][i] if noise[2] is not None else tau_cmd.copy()
        if limits is not None:
            np.clip(tau_app, -limits, limits, out=tau_app)
        torques[last], commands[last] = tau_app, tau_cmd
        if not np.all(np.abs(tau_cmd) <= problem.bound):
            return LoopOutcome(states, torques, commands, Divergence(last, x.copy(), tau_cmd.copy(), problem.bound))
    else:  # between samples: the held torque
        torques[last], commands[last] = torques[last - 1], commands[last - 1]
    if progress is not None:
        progress(n - 1, n - 1)
    return LoopOutcome(states, torques, commands)
