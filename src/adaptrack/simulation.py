r"""Closed-loop simulation: fixed-step RK4 on :math:`x = [q, \dot q, \hat\phi]` (continuous mode).

The plant is Pinocchio's forward dynamics (ABA) on the *true* model — the nominal URDF plus the
payloads attached at the time — with the joint viscous friction applied. Controller states
(the estimates) are integrated jointly with the plant, exactly as the lesson's programs do.

Payload events (attach at ``t_on``, detach at ``t_off``) take effect at the first step boundary
at or after the event time, so that RK4 never integrates across a jump of the plant.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .controllers import Controller, SlotineLi
from .errors import InvalidParameter, SimulationDiverged
from .gains import check_step
from .parameters import ParameterSpace
from .regressor import Dynamics
from .results import Result
from .robots import Payload, Robot
from .trajectories import Trajectory

__all__ = ["Plant", "ScheduledPayload", "Simulation", "simulate"]


@dataclass(frozen=True)
class ScheduledPayload:
    """A payload attached from ``t_on`` until ``t_off`` (seconds; ``inf``: never detached)."""

    payload: Payload
    t_on: float = 0.0
    t_off: float = math.inf

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_on) and self.t_on >= 0.0):
            raise InvalidParameter(f"payload '{self.payload.name}': t_on must be >= 0 s, got {self.t_on}")
        if not self.t_off > self.t_on:
            raise InvalidParameter(
                f"payload '{self.payload.name}': t_off ({self.t_off}) must be after t_on ({self.t_on})"
            )

    def attached(self, t: float) -> bool:
        """Whether the payload is attached at time ``t``."""
        return self.t_on <= t < self.t_off


class Plant:
    """The true arm: the nominal robot plus a schedule of payloads.

    Args:
        robot: The nominal robot.
        payloads: Scheduled payloads.
        dt: Step used to snap events onto the grid [s].

    Attributes:
        phases: Sorted step indices at which the set of attached payloads changes, starting at 0.
        dynamics: Dynamics of the true model of each phase.
        theta: Full true parameter vector of each phase.
    """

    def __init__(self, robot: Robot, payloads: Sequence[ScheduledPayload] = (), dt: float = 1e-3):
        self.robot = robot
        self.payloads = tuple(payloads)
        for item in self.payloads:
            robot.frame_id(item.payload.frame)  # fails early, listing the frames
        space = ParameterSpace.for_robot(robot)
        events = {0}
        for item in self.payloads:
            for t in (item.t_on, item.t_off):
                if math.isfinite(t):
                    events.add(int(math.ceil(t / dt - 1e-9)))
        self.phase_steps = sorted(events)
        self.dynamics: list[Dynamics] = []
        self.theta: list[np.ndarray] = []
        self.attached: list[tuple[int, ...]] = []
        for step in self.phase_steps:
            t = step * dt
            active = tuple(i for i, item in enumerate(self.payloads) if item.attached(t + 1e-12))
            model = robot.with_payloads(self.payloads[i].payload for i in active)
            self.attached.append(active)
            self.dynamics.append(Dynamics(model))
            self.theta.append(space.theta_of(model))

    def phase_index(self, step: int) -> int:
        """Index of the phase that step ``step`` belongs to."""
        return int(np.searchsorted(self.phase_steps, step, side="right") - 1)


class Simulation:
    """A closed-loop run of one controller on one plant.

    Args:
        robot: The nominal robot (the controller's model comes from it).
        controller: The controller.
        trajectory: Desired motion.
        dt: Integration step [s].
        duration: Simulated time [s]; the run logs ``round(duration/dt) + 1`` samples.
        payloads: Scheduled payloads of the true plant.
        q0: Initial positions (default: the desired position at t = 0).
        dq0: Initial velocities (default: zero).
        check_stiffness: Check dt against the gains (warn / refuse), see
            :func:`~adaptrack.gains.check_step`.
        lyapunov: Compute V along the run when the truth lies in the controller's
            parameterization.
    """

    def __init__(
        self,
        robot: Robot,
        controller: Controller,
        trajectory: Trajectory,
        *,
        dt: float,
        duration: float,
        payloads: Sequence[ScheduledPayload] = (),
        q0: np.ndarray | None = None,
        dq0: np.ndarray | None = None,
        check_stiffness: bool = True,
        lyapunov: bool = True,
    ):
        if not (math.isfinite(dt) and dt > 0):
            raise InvalidParameter(f"dt must be a positive number of seconds, got {dt}")
        if not (math.isfinite(duration) and duration > 0):
            raise InvalidParameter(f"duration must be a positive number of seconds, got {duration}")
        if trajectory.nv != robot.nv:
            raise InvalidParameter(f"trajectory has {trajectory.nv} joints, robot '{robot.name}' has {robot.nv}")
        self.robot = robot
        self.controller = controller
        self.trajectory = trajectory
        self.dt = float(dt)
        self.duration = float(duration)
        self.n_samples = int(round(duration / dt)) + 1
        self.plant = Plant(robot, payloads, dt)
        q_init, _, _ = trajectory.evaluate(0.0)
        self.q0 = np.array(q_init if q0 is None else q0, dtype=float)
        self.dq0 = np.zeros(robot.nv) if dq0 is None else np.array(dq0, dtype=float)
        if self.q0.shape != (robot.nv,) or self.dq0.shape != (robot.nv,):
            raise InvalidParameter(f"q0 and dq0 must have shape ({robot.nv},)")
        self.lyapunov = lyapunov
        if check_stiffness:
            mass = Dynamics(robot.model).mass_matrix(self.q0)
            check_step(self.dt, mass, controller.gains, context=controller.name)

    def run(self, progress: Callable[[int, int], None] | None = None) -> Result:
        """Integrate the closed loop.

        Args:
            progress: Called as ``progress(done_steps, total_steps)`` now and then.

        Returns:
            The :class:`~adaptrack.results.Result`.

        Raises:
            SimulationDiverged: On the first non-finite state or torque; its ``result`` holds
                the samples up to the last finite one (``completed`` is False).
        """
        started = _time.perf_counter()
        nv = self.robot.nv
        controller = self.controller
        n = self.n_samples
        dt = self.dt
        half = 0.5 * dt
        # Desired motion at every grid point and every midpoint, evaluated once, vectorized.
        grid = np.arange(n) * dt
        q_d, dq_d, ddq_d = self.trajectory.sample(grid)
        mq_d, mdq_d, mddq_d = self.trajectory.sample(grid[:-1] + half)

        x = np.concatenate([self.q0, self.dq0, controller.initial_state()])
        states = np.empty((n, x.size))
        torques = np.empty((n, nv))
        states[0] = x
        plant = self.plant
        phase_steps = plant.phase_steps[1:] + [n + 1]
        phase = 0
        dyn = plant.dynamics[0]
        forward = dyn.forward_dynamics
        evaluate_into = controller.evaluate_into
        isfinite = np.isfinite

        # Every stage works in preallocated buffers: the stage state xs, the four slopes k1..k4
        # (each split into its dq, ddq and controller-rate views) and the torque. The arithmetic
        # is the textbook RK4 below, operation for operation, so results are bit-identical to
        #   k_i = f(x + c_i dt k_{i-1}),  x += dt/6 (k1 + 2 k2 + 2 k3 + k4).
        xs = np.empty_like(x)
        k1, k2, k3, k4 = (np.empty_like(x) for _ in range(4))
        acc = np.empty_like(x)
        tau = np.empty(nv)

        def split(v):  # (q, dq, controller state) views of a state or slope vector
            return v[:nv], v[nv : 2 * nv], v[2 * nv :]

        X, XS, K1, K2, K3, K4 = map(split, (x, xs, k1, k2, k3, k4))

        def rhs(state, qd, dqd, ddqd, out):
            """Closed-loop slope at ``state`` into ``out``; the torque into ``tau``."""
            q, dq, internal = state
            out_dq, out_ddq, out_rate = out
            evaluate_into(q, dq, qd, dqd, ddqd, internal, tau, out_rate)
            out_dq[...] = dq
            forward(q, dq, tau, out=out_ddq)

        report_every = max(1, n // 200)
        sixth = dt / 6.0
        for k in range(n - 1):
            while k >= phase_steps[phase]:
                phase += 1
                dyn = plant.dynamics[phase]
                forward = dyn.forward_dynamics
            rhs(X, q_d[k], dq_d[k], ddq_d[k], K1)
            torques[k] = tau
            np.add(x, np.multiply(k1, half, out=xs), out=xs)
            rhs(XS, mq_d[k], mdq_d[k], mddq_d[k], K2)
            np.add(x, np.multiply(k2, half, out=xs), out=xs)
            rhs(XS, mq_d[k], mdq_d[k], mddq_d[k], K3)
            np.add(x, np.multiply(k3, dt, out=xs), out=xs)
            rhs(XS, q_d[k + 1], dq_d[k + 1], ddq_d[k + 1], K4)
            # x + (dt/6) * (k1 + 2 k2 + 2 k3 + k4), evaluated in the same order.
            np.add(k1, np.multiply(k2, 2.0, out=acc), out=acc)
            acc += np.multiply(k3, 2.0, out=k3)
            acc += k4
            acc *= sixth
            x += acc
            if not (isfinite(x).all() and isfinite(torques[k]).all()):
                self._diverged(k, x, torques[k], states, torques, q_d, dq_d, started)
            states[k + 1] = x
            if progress is not None and k % report_every == 0:
                progress(k, n - 1)
        tau_last, _ = controller.evaluate(
            x[:nv], x[nv : 2 * nv], q_d[-1], dq_d[-1], ddq_d[-1], x[2 * nv :]
        )
        torques[-1] = tau_last
        if not np.isfinite(tau_last).all():
            self._diverged(n - 1, x, tau_last, states, torques, q_d, dq_d, started)
        if progress is not None:
            progress(n - 1, n - 1)
        return self._result(states, torques, q_d, dq_d, n, started, completed=True)

    def _diverged(self, k, x, tau, states, torques, q_d, dq_d, started):
        nv = self.robot.nv
        names = list(self.robot.joint_names)
        if not np.isfinite(tau).all():
            quantity, index, time = "tau", int(np.flatnonzero(~np.isfinite(tau))[0]), k * self.dt
        else:
            bad = int(np.flatnonzero(~np.isfinite(x))[0])
            time = (k + 1) * self.dt
            if bad < nv:
                quantity, index = "q", bad
            elif bad < 2 * nv:
                quantity, index = "dq", bad - nv
            else:
                quantity, index = "theta_hat", bad - 2 * nv
                names = list(self.controller.parameter_names) or [str(i) for i in range(index + 1)]
        partial = self._result(states, torques, q_d, dq_d, k + 1, started, completed=False)
        label = names[index] if index < len(names) else str(index)
        raise SimulationDiverged(time, quantity, label, partial)

    def _result(self, states, torques, q_d, dq_d, count, started, *, completed) -> Result:
        nv = self.robot.nv
        controller = self.controller
        states = states[:count]
        q = states[:, :nv]
        dq = states[:, nv : 2 * nv]
        e = q - q_d[:count]
        s = controller.filtered_error(e, dq - dq_d[:count])
        time = np.arange(count) * self.dt
        steps = np.arange(count)
        phase = np.searchsorted(self.plant.phase_steps, steps, side="right") - 1
        theta_hat = truth = lyap = None
        names: tuple[str, ...] = ()
        if isinstance(controller, SlotineLi):
            p = controller.parameterization.size
            theta_hat = states[:, 2 * nv : 2 * nv + p].copy()
            names = controller.parameter_names
            truth_by_phase = np.array([controller.parameterization.from_full(t) for t in self.plant.theta])
            truth = truth_by_phase[phase]
            representable = all(controller.parameterization.represents(t) for t in self.plant.theta)
            if self.lyapunov and representable:
                lyap = self._lyapunov(q, s, theta_hat - truth, phase, controller)
        return Result(
            controller=controller.name,
            robot=self.robot.name,
            joint_names=tuple(self.robot.joint_names),
            parameter_names=names,
            time=time,
            q=q.copy(),
            dq=dq.copy(),
            q_d=q_d[:count].copy(),
            dq_d=dq_d[:count].copy(),
            e=e,
            s=s,
            tau=torques[:count].copy(),
            theta_hat=theta_hat,
            theta_true=truth,
            V=lyap,
            phase=phase,
            event_times=tuple(step * self.dt for step in self.plant.phase_steps[1:]),
            completed=completed,
            wall_time=_time.perf_counter() - started,
        )

    def _lyapunov(self, q, s, phi_error, phase, controller: SlotineLi) -> np.ndarray:
        r""":math:`V = \tfrac12 s^T M(q) s + \tfrac12\tilde\phi^T\Gamma^{-1}\tilde\phi` per sample."""
        kinetic = np.empty(q.shape[0])
        for k in range(q.shape[0]):
            dyn = self.plant.dynamics[phase[k]]
            mass = dyn.mass_matrix(q[k])
            kinetic[k] = 0.5 * s[k] @ mass @ s[k]
        return kinetic + controller.law.lyapunov(phi_error)


def simulate(robot: Robot, controller: Controller, trajectory: Trajectory, **kwargs) -> Result:
    """Build a :class:`Simulation` and run it (keyword arguments as for the class)."""
    return Simulation(robot, controller, trajectory, **kwargs).run()
