r"""The reference engine: the closed loop in NumPy, once for continuous and once for sampled control.

Every declared controller runs here with no engine code of its own: the loop calls the
controller's :meth:`~adaptrack.control.Controller.evaluate_into` (its equations on NumPy)
and the plant's :meth:`~adaptrack.model.regressor.Dynamics.forward_dynamics` (Pinocchio's ABA plus
the joint friction). The accelerated engines are checked against these loops.

* **Continuous** (:func:`continuous_loop`): RK4 on :math:`x = [q, \dot q, \xi]`, the controller's
  states :math:`\xi` (estimates, filters) integrated jointly with the plant, exactly as the
  lesson's programs do; the textbook combination
  :math:`x \mathrel{+}= \tfrac{dt}{6}(k_1 + 2k_2 + 2k_3 + k_4)` in this order. Sensor and torque
  noise are drawn once per step and held over its four stages; saturation clips the applied torque.
* **Sampled** (:func:`sampled_loop`): at each sample instant the digital controller
  (:class:`~adaptrack.control.step.StepController`, the same update a robot loop calls)
  reads the (noisy) measurement, computes the torque (held by a zero-order hold over the period
  :math:`T_c`) and integrates its own states over :math:`T_c` with the measurement frozen
  (explicit Euler, or RK4), taking effect at the next sample; the plant runs RK4 substeps of ``dt``.

Both loops read the desired motion a chunk of :data:`~adaptrack.engines.base.CHUNK_STEPS`
steps at a time (:meth:`Problem.desired <adaptrack.engines.base.Problem.desired>`), so they
hold only the logged states and torques in memory for the whole run.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from adaptrack.control.step import StepController
from adaptrack.engines.base import CHUNK_STEPS, Divergence, Engine, LoopOutcome, Plan, Problem

__all__ = ["ReferenceEngine", "apply_torque", "continuous_loop", "measure", "sampled_loop"]


def measure(q, dq, noise_q, noise_dq, out_q, out_dq):
    """The controller's measurement: ``q + noise_q``, ``dq + noise_dq`` (rows, or ``None``) into the outputs."""
    if noise_q is not None:
        np.add(q, noise_q, out=out_q)
    else:
        out_q[...] = q
    if noise_dq is not None:
        np.add(dq, noise_dq, out=out_dq)
    else:
        out_dq[...] = dq
    return out_q, out_dq


def apply_torque(tau_command, factor, limits, out):
    r"""The torque the plant receives: :math:`\operatorname{sat}(\tau(1 + \sigma\xi))` into ``out``.

    Args:
        tau_command: Commanded torque [N m], shape (nv,).
        factor: Torque-noise factor :math:`1 + \sigma\xi`, shape (nv,), or ``None``.
        limits: Effort limits [N m], shape (nv,), or ``None`` (no saturation).
        out: Output, shape (nv,).
    """
    out[...] = tau_command
    if factor is not None:
        np.multiply(out, factor, out=out)
    if limits is not None:
        np.clip(out, -limits, limits, out=out)
    return out


def _checker(bound):
    """``ok(v)``: finite (and within ``bound`` when given), element-wise."""
    if bound is None:
        return np.isfinite
    return lambda v: np.isfinite(v) & (np.abs(v) <= bound)


def continuous_loop(problem: Problem, progress: Callable[[int, int], None] | None = None) -> LoopOutcome:
    """The continuous closed loop: one RK4 on plant and controller states (module notes)."""
    nv, n, dt = problem.nv, problem.n_samples, problem.dt
    half = 0.5 * dt
    controller, plant = problem.controller, problem.plant
    noise_q, noise_dq, noise_tau = problem.noise
    limits, bound = problem.torque_limits, problem.bound
    ok = _checker(bound)
    x = problem.initial_state()
    plain = noise_q is None and noise_dq is None and noise_tau is None and limits is None
    states = np.empty((n, x.size))
    torques = np.empty((n, nv))
    commands = torques if plain else np.empty((n, nv))  # plain: the plant gets the commanded torque
    states[0] = x
    phase_steps = plant.phase_steps[1:] + [n + 1]
    phase = 0
    forward = plant.dynamics[0].forward_dynamics
    problem.controller.enter_phase(0)  # a controller on the true model follows the plant's payload phase
    evaluate_into = controller.evaluate_into
    chunk_start, chunk_end = 0, 0  # the desired motion of steps chunk_start .. chunk_end - 1
    tau_cmd, tau_app = np.empty(nv), np.empty(nv)
    meas_q, meas_dq = np.empty(nv), np.empty(nv)
    xs = np.empty_like(x)
    k1, k2, k3, k4 = (np.empty_like(x) for _ in range(4))
    acc = np.empty_like(x)
    sixth = dt / 6.0

    if plain:  # the lesson's loop: the controller reads the state itself, the plant gets its torque
        tau_app = tau_cmd

    def rhs(state, qd, dqd, ddqd, i, out):
        """Closed-loop slope at ``state`` into ``out``; the torques into ``tau_cmd``, ``tau_app``."""
        q, dq = state[:nv], state[nv : 2 * nv]
        if plain:
            evaluate_into(q, dq, qd, dqd, ddqd, state[2 * nv :], tau_cmd, out[2 * nv :])
        else:
            mq, mdq = measure(
                q,
                dq,
                None if noise_q is None else noise_q[i],
                None if noise_dq is None else noise_dq[i],
                meas_q,
                meas_dq,
            )
            evaluate_into(mq, mdq, qd, dqd, ddqd, state[2 * nv :], tau_cmd, out[2 * nv :])
            apply_torque(tau_cmd, None if noise_tau is None else noise_tau[i], limits, tau_app)
        out[:nv] = dq
        forward(q, dq, tau_app, out=out[nv : 2 * nv])

    report_every = max(1, n // 200)
    for k in range(n - 1):
        while k >= phase_steps[phase]:
            phase += 1
            forward = plant.dynamics[phase].forward_dynamics
            problem.controller.enter_phase(phase)
        if k == chunk_end:  # grid points k .. chunk_end and the midpoints of the chunk's steps
            chunk_start, chunk_end = k, min(k + CHUNK_STEPS, n - 1)
            q_d, dq_d, ddq_d = problem.desired(chunk_start, chunk_end + 1)
            mq_d, mdq_d, mddq_d = problem.desired_midpoints(chunk_start, chunk_end)
        i = k - chunk_start
        rhs(x, q_d[i], dq_d[i], ddq_d[i], k, k1)
        torques[k], commands[k] = tau_app, tau_cmd
        np.add(x, np.multiply(k1, half, out=xs), out=xs)
        rhs(xs, mq_d[i], mdq_d[i], mddq_d[i], k, k2)
        np.add(x, np.multiply(k2, half, out=xs), out=xs)
        rhs(xs, mq_d[i], mdq_d[i], mddq_d[i], k, k3)
        np.add(x, np.multiply(k3, dt, out=xs), out=xs)
        rhs(xs, q_d[i + 1], dq_d[i + 1], ddq_d[i + 1], k, k4)
        # x + (dt/6) (k1 + 2 k2 + 2 k3 + k4), in this order, in place (the same bits).
        np.add(k1, np.multiply(k2, 2.0, out=acc), out=acc)
        acc += np.multiply(k3, 2.0, out=k3)
        acc += k4
        acc *= sixth
        x += acc
        if not (ok(x).all() and ok(commands[k]).all()):
            return _outcome(problem, states, torques, commands, Divergence(k, x.copy(), commands[k].copy(), bound))
        states[k + 1] = x
        if progress is not None and k % report_every == 0:
            progress(k, n - 1)
    last = n - 1
    mq, mdq = measure(
        x[:nv],
        x[nv : 2 * nv],
        None if noise_q is None else noise_q[last],
        None if noise_dq is None else noise_dq[last],
        meas_q,
        meas_dq,
    )
    q_d, dq_d, ddq_d = problem.desired(last, n)
    evaluate_into(mq, mdq, q_d[0], dq_d[0], ddq_d[0], x[2 * nv :], tau_cmd, np.empty(x.size - 2 * nv))
    if not plain:
        apply_torque(tau_cmd, None if noise_tau is None else noise_tau[last], limits, tau_app)
    torques[last], commands[last] = tau_app, tau_cmd
    if not ok(tau_cmd).all():
        return _outcome(problem, states, torques, commands, Divergence(last, x.copy(), tau_cmd.copy(), bound))
    if progress is not None:
        progress(n - 1, n - 1)
    return _outcome(problem, states, torques, commands, None)


def sampled_loop(problem: Problem, progress: Callable[[int, int], None] | None = None) -> LoopOutcome:
    """The sampled closed loop: a :class:`~adaptrack.control.step.StepController` every ``control_steps`` steps."""
    nv, n, dt, m = problem.nv, problem.n_samples, problem.dt, problem.control_steps
    half = 0.5 * dt
    plant = problem.plant
    noise_q, noise_dq, noise_tau = problem.noise
    limits, bound = problem.torque_limits, problem.bound
    ok = _checker(bound)
    x = problem.initial_state()
    states = np.empty((n, x.size))
    torques = np.empty((n, nv))
    commands = np.empty((n, nv))
    states[0] = x
    phase_steps = plant.phase_steps[1:] + [n + 1]
    phase = 0
    forward = plant.dynamics[0].forward_dynamics
    problem.controller.enter_phase(0)  # a controller on the true model follows the plant's payload phase
    digital = StepController(
        problem.controller,
        problem.trajectory,
        1.0 / (m * dt),
        adaptation_integrator=problem.adaptation_integrator,
        timing=False,
    )
    digital.period = m * dt  # the plant's own grid: the same bits as the compiled loops' period
    digital.reset(
        x[2 * nv :].copy()
    )  # the run's initial states (the composite law's filters: consistent with the start)
    tau_cmd, tau_app = np.empty(nv), np.empty(nv)
    meas_q, meas_dq = np.empty(nv), np.empty(nv)
    p_state = x[: 2 * nv]  # plant state view
    xi = x[2 * nv :]  # controller state view (held between samples)
    ps = np.empty(2 * nv)
    s1, s2, s3, s4 = (np.empty(2 * nv) for _ in range(4))

    def plant_rhs(state, out):
        out[:nv] = state[nv:]
        forward(state[:nv], state[nv:], tau_app, out=out[nv:])

    window = [0, 0, None]  # grid points window[0] .. window[1] - 1 of the desired motion, and their rows

    def control(k, i):
        """The sample at step k: torque from the measurement; the controller's next states in ``digital``."""
        mq, mdq = measure(
            p_state[:nv],
            p_state[nv:],
            None if noise_q is None else noise_q[i],
            None if noise_dq is None else noise_dq[i],
            meas_q,
            meas_dq,
        )
        if not window[0] <= k < window[1]:
            window[0], window[1] = k, min(k + CHUNK_STEPS, n)
            window[2] = problem.desired(window[0], window[1])
        q_d, dq_d, ddq_d = window[2]
        j = k - window[0]
        tau_cmd[...] = digital.update(mq, mdq, q_d[j], dq_d[j], ddq_d[j])
        apply_torque(tau_cmd, None if noise_tau is None else noise_tau[i], limits, tau_app)

    report_every = max(1, n // 200)
    for k in range(n - 1):
        while k >= phase_steps[phase]:
            phase += 1
            forward = plant.dynamics[phase].forward_dynamics
            problem.controller.enter_phase(phase)
        if k % m == 0:
            control(k, k // m)
        torques[k], commands[k] = tau_app, tau_cmd
        plant_rhs(p_state, s1)
        np.add(p_state, s1 * half, out=ps)
        plant_rhs(ps, s2)
        np.add(p_state, s2 * half, out=ps)
        plant_rhs(ps, s3)
        np.add(p_state, s3 * dt, out=ps)
        plant_rhs(ps, s4)
        p_state += (dt / 6.0) * (s1 + 2.0 * s2 + 2.0 * s3 + s4)
        if (k + 1) % m == 0 and xi.size:
            xi[...] = digital.state  # the new estimates take effect at the next sample
        if not (ok(x).all() and ok(tau_cmd).all()):
            return _outcome(problem, states, torques, commands, Divergence(k, x.copy(), tau_cmd.copy(), bound))
        states[k + 1] = x
        if progress is not None and k % report_every == 0:
            progress(k, n - 1)
    last = n - 1
    if last % m != 0:  # between samples: the held torque
        torques[last], commands[last] = tau_app, tau_cmd
    else:  # a control instant: the torque there
        control(last, last // m)  # (the states it advances are not used any more)
        torques[last], commands[last] = tau_app, tau_cmd
        if not ok(tau_cmd).all():
            return _outcome(problem, states, torques, commands, Divergence(last, x.copy(), tau_cmd.copy(), bound))
    if progress is not None:
        progress(n - 1, n - 1)
    return _outcome(problem, states, torques, commands, None)


def _outcome(problem, states, torques, commands, divergence) -> LoopOutcome:
    return LoopOutcome(states, torques, None if problem.ideal else commands, divergence)


class ReferenceEngine(Engine):
    """The NumPy loops above: every declared controller, every plant option, both modes."""

    name = "reference"
    order = 0
    description = "NumPy loop (continuous RK4, or sampled with ZOH): every controller, the reference"

    def plan(self, problem: Problem) -> Plan | str:
        if problem.external_plant is not None:
            plant = problem.external_plant
            return f"the plant is {plant.label} (engine '{plant.engine}')"
        return Plan(
            self.name,
            "sampled" if problem.sampled else "continuous",
            rank=100,
            note="the controller's own NumPy equations, stage by stage",
        )

    def run(self, problem: Problem, plan: Plan, progress=None) -> LoopOutcome:
        loop = sampled_loop if problem.sampled else continuous_loop
        return loop(problem, progress)
