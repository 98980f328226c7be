r"""Closed-loop simulation: fixed-step RK4 on :math:`x = [q, \dot q, \hat\phi]` (continuous mode).

The plant is Pinocchio's forward dynamics (ABA) on the *true* model — the nominal URDF plus the
payloads attached at the time — with the joint viscous friction applied. Controller states
(the estimates) are integrated jointly with the plant, exactly as the lesson's programs do.

Payload events (attach at ``t_on``, detach at ``t_off``) take effect at the first step boundary
at or after the event time, so that RK4 never integrates across a jump of the plant.

Realistic plants and digital control (all off by default; the ideal continuous loop is then
the one above, bit for bit):

* **Plant terms.** Coulomb friction :math:`f_c\tanh(\dot q/\varepsilon_p)` (``coulomb``, per
  joint, or ``"urdf"`` for the URDF's ``<dynamics friction>`` = ``model.friction``; by default
  none, as before) and joint armature
  (``armature`` → ``model.armature``, which Pinocchio's ABA/CRBA include). The controller's
  nominal model knows neither unless its parameter space has the Coulomb / armature columns.
* **Torque saturation** (``saturation=True``): the plant receives :math:`\tau` clipped at the
  URDF effort limits; :attr:`Result.tau` is the applied torque, :attr:`Result.tau_command` the
  commanded one.
* **Noise** (seeded by ``seed``; same seed → identical arrays, byte-identical CSV): sensor noise
  on the measured :math:`q, \dot q` (``sensor_noise=(std_q, std_dq)``), relative torque noise
  :math:`\tau_{applied} = \tau(1 + \sigma\xi)` (``torque_noise=σ``), drawn once per control
  sample (continuous mode: once per step, held over its four RK4 stages). Independent streams, so
  switching one on does not change the others' draws.
* **Sampled control** (``mode="sampled"``, ``control_rate`` f_c Hz; 1/f_c must be a whole number
  of steps ``dt``): at each sample instant the controller reads the (noisy) state and the desired
  motion, computes :math:`\tau`, held by a zero-order hold for the period :math:`T_c = 1/f_c`
  while the plant is integrated in RK4 substeps of ``dt``; the controller's states (estimates)
  are integrated over :math:`T_c` with the measurements frozen, by explicit Euler (what a real
  controller does, default) or RK4 (``adaptation_integrator``), and the new estimates take effect
  at the next sample. Logged estimates are therefore held between samples.

In the noisy / sampled modes a state beyond :data:`DIVERGENCE_BOUND` also counts as diverged (an
unstable sampled loop grows geometrically long before it overflows).
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .controllers import Controller, SlotineLi
from .errors import InvalidParameter, SimulationDiverged
from .parameters import DEFAULT_COULOMB_EPSILON, ParameterSpace
from .regressor import Dynamics
from .results import Diagnostics, Result
from .robots import Payload, Robot
from .trajectories import Trajectory

__all__ = ["DIVERGENCE_BOUND", "Plant", "ScheduledPayload", "Simulation", "simulate"]

#: |state| above which the noisy / sampled loops report divergence.
DIVERGENCE_BOUND = 1e8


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
    r"""The true arm: the nominal robot plus a schedule of payloads.

    Args:
        robot: The nominal robot.
        payloads: Scheduled payloads.
        dt: Step used to snap events onto the grid [s].
        space: Parameter space of :attr:`theta` (default: the robot's default layout; the
            simulation passes the controller's, which may have Coulomb / armature blocks).
        coulomb: Coulomb friction per joint [N m], or ``"urdf"`` for the URDF's
            ``<dynamics friction>`` (``model.friction``); ``None`` (default): none.
        coulomb_epsilon: :math:`\varepsilon_p` [rad/s] of :math:`f_c\tanh(\dot q/\varepsilon_p)`.
        armature: Joint armature per joint [kg m^2] (default: the URDF's, usually zero).

    Attributes:
        phases: Sorted step indices at which the set of attached payloads changes, starting at 0.
        dynamics: Dynamics of the true model of each phase.
        theta: Full true parameter vector of each phase.
    """

    def __init__(
        self,
        robot: Robot,
        payloads: Sequence[ScheduledPayload] = (),
        dt: float = 1e-3,
        *,
        space: ParameterSpace | None = None,
        coulomb: np.ndarray | None = None,
        coulomb_epsilon: float = DEFAULT_COULOMB_EPSILON,
        armature: np.ndarray | None = None,
    ):
        self.robot = robot
        self.payloads = tuple(payloads)
        for item in self.payloads:
            robot.frame_id(item.payload.frame)  # fails early, listing the frames
        space = ParameterSpace.for_robot(robot) if space is None else space
        nv = robot.nv
        if isinstance(coulomb, str):
            if coulomb != "urdf":
                raise InvalidParameter(f"coulomb: a list of N m per joint or 'urdf', got {coulomb!r}")
            coulomb = np.asarray(robot.model.friction, dtype=float).copy()
        self.coulomb = None if coulomb is None else _joint_vector("coulomb", coulomb, nv, robot)
        self.armature = None if armature is None else _joint_vector("armature", armature, nv, robot)
        if not (math.isfinite(coulomb_epsilon) and coulomb_epsilon > 0):
            raise InvalidParameter(f"coulomb_epsilon must be > 0 rad/s, got {coulomb_epsilon}")
        self.coulomb_epsilon = float(coulomb_epsilon)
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
            if self.coulomb is not None:
                model.friction[:] = self.coulomb
            if self.armature is not None:
                model.armature[:] = self.armature
            self.attached.append(active)
            eps = self.coulomb_epsilon if self.coulomb is not None else None
            self.dynamics.append(Dynamics(model, friction_epsilon=eps))
            self.theta.append(space.theta_of(model))

    def phase_index(self, step: int) -> int:
        """Index of the phase that step ``step`` belongs to."""
        return int(np.searchsorted(self.phase_steps, step, side="right") - 1)


def _joint_vector(label: str, value, nv: int, robot: Robot) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(nv, float(array))
    if array.shape != (nv,) or not np.all(np.isfinite(array)) or np.any(array < 0):
        raise InvalidParameter(
            f"{label}: expected {nv} finite values >= 0 (joints {', '.join(robot.joint_names)}), got {value}"
        )
    return array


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
        check_stiffness: Check dt against the fastest mode of this closed loop (plant of every
            payload phase, this controller), warn / refuse: see
            :func:`~adaptrack.step_check.check_closed_loop_step`.
        lyapunov: Compute V along the run when the truth lies in the controller's
            parameterization in the identifiable sense (else :attr:`Result.V_note` says why).
        mode: ``"continuous"`` (controller integrated jointly with the plant) or ``"sampled"``
            (digital controller at ``control_rate`` Hz with a zero-order hold; module notes).
        control_rate: f_c [Hz] of the sampled mode; 1/f_c must be a multiple of ``dt``.
        adaptation_integrator: Sampled mode: ``"euler"`` or ``"rk4"`` over the control period.
        saturation: Clip the plant's torque at the URDF effort limits.
        sensor_noise: ``(std_q [rad], std_dq [rad/s])`` of the measurement noise, or ``None``.
        torque_noise: Relative standard deviation of the applied torque (0.05 = 5 %).
        seed: Seed of the noise streams.
        coulomb, coulomb_epsilon, armature: Plant terms, see :class:`Plant`.
        diagnostics: Compute the post-hoc diagnostics (:class:`~adaptrack.results.Diagnostics`).
        diagnostics_window: Sliding window [s] of the excitation diagnostic.
        mujoco: :class:`~adaptrack.mujoco_plant.MujocoSettings` to run the plant in MuJoCo
            instead (the sampled mode only: the controller through its step API; ``dt`` is the
            logging step, a whole number of MuJoCo timesteps), or ``None``.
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
        mode: str = "continuous",
        control_rate: float | None = None,
        adaptation_integrator: str = "euler",
        saturation: bool = False,
        sensor_noise: tuple[float, float] | None = None,
        torque_noise: float = 0.0,
        seed: int = 0,
        coulomb: np.ndarray | None = None,
        coulomb_epsilon: float = DEFAULT_COULOMB_EPSILON,
        armature: np.ndarray | None = None,
        diagnostics: bool = False,
        diagnostics_window: float = 2.0,
        mujoco=None,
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
        space = controller.parameterization.space if isinstance(controller, SlotineLi) else None
        self.plant = Plant(
            robot, payloads, dt, space=space, coulomb=coulomb, coulomb_epsilon=coulomb_epsilon, armature=armature
        )
        self._configure_realism(
            mode, control_rate, adaptation_integrator, saturation, sensor_noise, torque_noise, seed
        )
        if not (math.isfinite(diagnostics_window) and diagnostics_window > 0):
            raise InvalidParameter(f"diagnostics_window must be > 0 s, got {diagnostics_window}")
        self.diagnostics = bool(diagnostics)
        self.diagnostics_window = float(diagnostics_window)
        q_init, _, _ = trajectory.evaluate(0.0)
        self.q0 = np.array(q_init if q0 is None else q0, dtype=float)
        self.dq0 = np.zeros(robot.nv) if dq0 is None else np.array(dq0, dtype=float)
        if self.q0.shape != (robot.nv,) or self.dq0.shape != (robot.nv,):
            raise InvalidParameter(f"q0 and dq0 must have shape ({robot.nv},)")
        self.lyapunov = lyapunov
        self.mujoco = mujoco
        self.mujoco_plant = None
        if mujoco is not None:
            self._configure_mujoco(mujoco, coulomb)
        if check_stiffness:  # the closed loop actually simulated: plant per phase, this controller
            from .step_check import check_closed_loop_step

            self.step_report = check_closed_loop_step(self.dt, controller, self.plant, trajectory, self.q0, self.dq0,
                                                      context=controller.name)

    def _configure_realism(self, mode, control_rate, integrator, saturation, sensor_noise, torque_noise, seed):
        if mode not in ("continuous", "sampled"):
            raise InvalidParameter(f"mode must be 'continuous' or 'sampled', got {mode!r}")
        if integrator not in ("euler", "rk4"):
            raise InvalidParameter(f"adaptation_integrator must be 'euler' or 'rk4', got {integrator!r}")
        self.mode = mode
        self.adaptation_integrator = integrator
        self.control_rate = None
        self.control_steps = 1
        if mode == "sampled":
            if control_rate is None or not (math.isfinite(control_rate) and control_rate > 0):
                raise InvalidParameter(f"sampled mode needs a control_rate > 0 Hz, got {control_rate}")
            ratio = 1.0 / (float(control_rate) * self.dt)
            steps = int(round(ratio))
            if steps < 1 or abs(ratio - steps) > 1e-6 * max(1.0, ratio):
                raise InvalidParameter(
                    f"control period 1/{control_rate:g} Hz = {1.0 / control_rate:.6g} s is not a whole number of "
                    f"steps dt = {self.dt:g} s; choose dt = {1.0 / control_rate:.6g} s / k"
                )
            self.control_rate = float(control_rate)
            self.control_steps = steps
        elif control_rate is not None:
            raise InvalidParameter("control_rate applies to the sampled mode only")
        self.saturation = bool(saturation)
        limits = np.asarray(self.robot.model.effortLimit, dtype=float)
        if self.saturation and not np.all((limits > 0) & np.isfinite(limits)):
            raise InvalidParameter(
                f"saturation needs positive finite effort limits in the URDF, got {limits.tolist()} "
                f"(joints {', '.join(self.robot.joint_names)})"
            )
        self.torque_limits = limits
        if sensor_noise is not None:
            sensor_noise = tuple(float(v) for v in sensor_noise)
            if len(sensor_noise) != 2 or not all(math.isfinite(v) and v >= 0 for v in sensor_noise):
                raise InvalidParameter(f"sensor_noise must be (std_q, std_dq) >= 0, got {sensor_noise}")
            if not any(sensor_noise):
                sensor_noise = None
        self.sensor_noise = sensor_noise
        if not (math.isfinite(torque_noise) and torque_noise >= 0):
            raise InvalidParameter(f"torque_noise must be >= 0, got {torque_noise}")
        self.torque_noise = float(torque_noise)
        self.seed = int(seed)
        self._ideal = mode == "continuous" and not self.saturation and sensor_noise is None and self.torque_noise == 0.0

    def _configure_mujoco(self, settings, coulomb) -> None:
        from .mujoco_plant import MujocoPlant

        if self.mode != "sampled":
            raise InvalidParameter("the MuJoCo plant runs the controller sampled: mode must be 'sampled'")
        if coulomb is not None:
            raise InvalidParameter("coulomb is the Pinocchio plant's smoothed friction; MuJoCo's is frictionloss")
        ratio = self.dt / settings.timestep
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
            raise InvalidParameter(
                f"timestep {settings.timestep:g} s must divide the logging step dt = {self.dt:g} s"
            )
        if self.saturation and not settings.ctrlrange:
            raise InvalidParameter("saturation: the MuJoCo plant clips at its ctrlrange, which is off")
        events = [step * self.dt for step in self.plant.phase_steps]
        armature = settings.armature
        if armature is None and self.plant.armature is not None:
            armature = tuple(self.plant.armature)
            from dataclasses import replace

            settings = replace(settings, armature=armature)
            self.mujoco = settings
        self.mujoco_plant = MujocoPlant(self.robot, self.plant.payloads, settings, event_times=events)

    def _run_mujoco(self, progress) -> Result:
        """The sampled loop on the MuJoCo plant (:func:`~adaptrack.mujoco_plant.mujoco_loop`)."""
        from types import SimpleNamespace

        from .mujoco_plant import mujoco_loop, step_timing

        started = _time.perf_counter()
        n, dt, m = self.n_samples, self.dt, self.control_steps
        q_d, dq_d, _ = self.trajectory.sample(np.arange(n) * dt)
        problem = SimpleNamespace(
            controller=self.controller, dt=dt, n_samples=n, q0=self.q0, dq0=self.dq0, control_steps=m,
            adaptation_integrator=self.adaptation_integrator, noise=self._noise((n - 1) // m + 1),
            bound=DIVERGENCE_BOUND, phase_steps=self.plant.phase_steps,
        )
        states, torques, commands, bad = mujoco_loop(
            problem, self.mujoco_plant, self.trajectory, self.control_rate, progress
        )
        self._commands = commands
        self.step_timing = step_timing(problem.step_controller)
        if bad >= 0:
            self._diverged(bad, states[min(bad + 1, n - 1)], commands[bad], states, torques, q_d, dq_d, started,
                           bound=DIVERGENCE_BOUND)
        return self._finish(self._result(states, torques, q_d, dq_d, n, started, completed=True))

    def _noise(self, count: int) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Seeded noise per control sample: q [rad], dq [rad/s] and the torque factor (1 + σξ)."""
        nv = self.robot.nv
        streams = [np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(3)]
        nq = ndq = ntau = None
        if self.sensor_noise is not None:
            std_q, std_dq = self.sensor_noise
            nq = streams[0].normal(scale=std_q, size=(count, nv)) if std_q > 0 else None
            ndq = streams[1].normal(scale=std_dq, size=(count, nv)) if std_dq > 0 else None
        if self.torque_noise > 0:
            ntau = 1.0 + streams[2].normal(scale=self.torque_noise, size=(count, nv))
        return nq, ndq, ntau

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
        # A diverging run overflows before the check catches it: report the divergence (time,
        # quantity, joint), not numpy's overflow warnings.
        with np.errstate(over="ignore", invalid="ignore"):
            return self._run(progress)

    def _run(self, progress: Callable[[int, int], None] | None) -> Result:
        """Dispatch to the loop that fits: MuJoCo, general (realistic plant), scalar (1 DOF) or ideal."""
        if self.mujoco_plant is not None:
            return self._run_mujoco(progress)
        if not self._ideal:
            return self._run_general(progress)
        self._scalar = self._scalar_model() if self.robot.nv == 1 else None
        if self._scalar is not None:
            return self._run_scalar(progress)
        friction = self._uniform_plant_friction()
        if getattr(self.controller, "jit", False) and friction is not None:
            return self._run_compiled(progress, *friction)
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
        controller.enter_phase(0)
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
                controller.enter_phase(phase)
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
        return self._finish(self._result(states, torques, q_d, dq_d, n, started, completed=True))

    def _uniform_plant_friction(self):
        """(damping, coulomb or None, eps_p) shared by every payload phase, or ``None`` if not."""
        first = self.plant.dynamics[0]
        for dyn in self.plant.dynamics[1:]:
            if not (np.array_equal(dyn._damping, first._damping) and np.array_equal(dyn._friction, first._friction)
                    and dyn._has_friction == first._has_friction):
                return None
        coulomb = np.asarray(first._friction, float).copy() if first._has_friction else None
        return np.asarray(first._damping, float).copy(), coulomb, 1.0 / first._inv_eps_p

    def _run_compiled(self, progress, damping, coulomb, epsilon) -> Result:
        r"""The ideal continuous loop on the compiled glue (:mod:`adaptrack.compiled`).

        The same RK4 on :math:`[q, \dot q, \hat\phi]` as the NumPy loop of :meth:`_run`, with
        the controller's terms and the RK4 bookkeeping compiled; results equal to rounding.
        """
        started = _time.perf_counter()
        nv, n, dt = self.robot.nv, self.n_samples, self.dt
        controller = self.controller
        compiled = controller.compiled
        compiled.bind_plant(dt, damping, coulomb, epsilon)
        grid = np.arange(n) * dt
        q_d, dq_d, ddq_d = self.trajectory.sample(grid)
        mq_d, mdq_d, mddq_d = self.trajectory.sample(grid[:-1] + 0.5 * dt)
        table = np.empty((2 * n - 1, 3 * nv))
        table[0::2] = np.hstack([q_d, dq_d, ddq_d])
        table[1::2] = np.hstack([mq_d, mdq_d, mddq_d])
        x0 = np.concatenate([self.q0, self.dq0, controller.initial_state()])
        states = np.empty((n, x0.size))
        torques = np.empty((n, nv))
        states[0] = x0
        plant = self.plant
        phases = [(step, dyn.model, dyn.data) for step, dyn in zip(plant.phase_steps, plant.dynamics)]
        bad = compiled.run_rk4(x0, table, states, torques, phases, progress)
        x = states[bad + 1] if bad >= 0 else states[-1]
        if bad >= 0:
            self._diverged(bad, x, torques[bad], states, torques, q_d, dq_d, started)
        tau_last, _ = controller.evaluate(x[:nv], x[nv : 2 * nv], q_d[-1], dq_d[-1], ddq_d[-1], x[2 * nv :])
        torques[-1] = tau_last
        if not np.isfinite(tau_last).all():
            self._diverged(n - 1, x, tau_last, states, torques, q_d, dq_d, started)
        if progress is not None:
            progress(n - 1, n - 1)
        return self._finish(self._result(states, torques, q_d, dq_d, n, started, completed=True))

    def _run_compiled_sampled(self, progress, damping, coulomb, epsilon) -> Result:
        """The sampled loop (Euler adaptation) on the compiled glue; the same as :meth:`_run_general`'s."""
        started = _time.perf_counter()
        nv, n, dt, m = self.robot.nv, self.n_samples, self.dt, self.control_steps
        controller = self.controller
        compiled = controller.compiled
        compiled.bind_plant(dt, damping, coulomb, epsilon)
        compiled.bind_sampled(m * dt, self.torque_limits if self.saturation else None, DIVERGENCE_BOUND)
        q_d, dq_d, ddq_d = self.trajectory.sample(np.arange(n) * dt)
        table = np.zeros((2 * n - 1, 3 * nv))
        table[0::2] = np.hstack([q_d, dq_d, ddq_d])
        noise = self._noise((n - 1) // m + 1)
        x0 = np.concatenate([self.q0, self.dq0, controller.initial_state()])
        states, torques, commands = np.empty((n, x0.size)), np.empty((n, nv)), np.empty((n, nv))
        states[0] = x0
        self._commands = commands
        phases = [(step, dyn.model, dyn.data) for step, dyn in zip(self.plant.phase_steps, self.plant.dynamics)]
        bad = compiled.run_sampled(x0, table, states, torques, commands, phases, m, noise, progress)
        if bad >= 0:
            self._diverged(bad, states[bad + 1], commands[bad], states, torques, q_d, dq_d, started,
                           bound=DIVERGENCE_BOUND)
        last = n - 1
        x = states[-1]
        if last % m == 0:  # the last sample is a control instant: the torque there
            i = last // m
            mq = x[:nv] + (noise[0][i] if noise[0] is not None else 0.0)
            mdq = x[nv : 2 * nv] + (noise[1][i] if noise[1] is not None else 0.0)
            tau_cmd, _ = controller.evaluate(mq, mdq, q_d[last], dq_d[last], ddq_d[last], x[2 * nv :])
            tau_app = tau_cmd * noise[2][i] if noise[2] is not None else tau_cmd.copy()
            if self.saturation:
                np.clip(tau_app, -self.torque_limits, self.torque_limits, out=tau_app)
            torques[last], commands[last] = tau_app, tau_cmd
            if not np.all(np.abs(tau_cmd) <= DIVERGENCE_BOUND):
                self._diverged(last, x, tau_cmd, states, torques, q_d, dq_d, started, bound=DIVERGENCE_BOUND)
        else:  # between samples: the held torque
            torques[last], commands[last] = torques[last - 1], commands[last - 1]
        if progress is not None:
            progress(n - 1, n - 1)
        return self._finish(self._result(states, torques, q_d, dq_d, n, started, completed=True))

    def _scalar_model(self):
        r"""Coefficients of the 1-DOF fast path, or ``None`` when it does not apply.

        With one joint, :math:`M` is constant and :math:`C = 0`, so the Slotine–Li regressor
        row is :math:`\ddot q_r A + \cos q\,U + \sin q\,W + \dot q B + C_0` and the plant
        :math:`\ddot q = (\tau - b\dot q - g_c\cos q - g_s\sin q - g_0)/M`. The coefficients
        are read off Pinocchio once and checked at random states (relative 1e-12), else the
        general loop runs. Applies to the gradient law with a diagonal gain on the fast path.
        """
        from .adaptation import Gradient

        controller = self.controller
        if type(controller) is not SlotineLi or not controller._fast or type(controller.law) is not Gradient:
            return None
        if not controller.jit:  # the NumPy reference: no compiled code at all
            return None
        if not controller.law._diagonal:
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
        for pdyn in self.plant.dynamics:
            if pdyn._has_friction:
                return None
            one = lambda q, dq, tau: float(pdyn.forward_dynamics(np.array([q]), np.array([dq]), np.array([tau]))[0])  # noqa: E731
            mass = float(pdyn.mass_matrix(np.zeros(1))[0, 0])
            g = [float(pdyn.gravity(np.array([v]))[0]) for v in (0.0, 0.5 * math.pi, math.pi)]
            gc, g0 = 0.5 * (g[0] - g[2]), 0.5 * (g[0] + g[2])
            gs, damping = g[1] - g0, float(pdyn._damping[0])
            for q, dq, tau in rng.normal(scale=2.0, size=(6, 3)):
                model = (tau - damping * dq - (gc * math.cos(q) + gs * math.sin(q) + g0)) / mass
                exact = one(q, dq, tau)
                if abs(model - exact) > 1e-12 * max(1.0, abs(exact), abs(tau) / mass):
                    return None
            plants.append((1.0 / mass, damping, gc, gs, g0))
        gains = controller.gains
        neg_gamma = tuple(float(v) for v in controller.law._neg_gamma_diag)
        return rows, known_terms, plants, float(gains.Lambda[0, 0]), float(gains.K_D[0, 0]), neg_gamma

    def _run_scalar(self, progress=None) -> Result:
        """The ideal continuous loop for one joint, compiled (see :meth:`_scalar_model`)."""
        from .compiled import kernels

        started = _time.perf_counter()
        rows, known_terms, plants, lam, kd, neg_gamma = self._scalar
        n, dt = self.n_samples, self.dt
        grid = np.arange(n) * dt
        q_d, dq_d, ddq_d = self.trajectory.sample(grid)
        mq_d, mdq_d, mddq_d = self.trajectory.sample(grid[:-1] + 0.5 * dt)
        desired = np.zeros((6, n))
        desired[:3] = np.vstack([q_d[:, 0], dq_d[:, 0], ddq_d[:, 0]])
        desired[3:, : n - 1] = np.vstack([mq_d[:, 0], mdq_d[:, 0], mddq_d[:, 0]])
        x = np.concatenate([self.q0, self.dq0, self.controller.initial_state()]).astype(float)
        states = np.empty((n, x.size))
        states[0] = x
        taus = np.zeros(n)
        args = (np.array(rows, float).reshape(5, -1), np.array(known_terms, float), np.array(plants, float),
                np.array(self.plant.phase_steps, dtype=np.int64), np.array([lam, kd, *neg_gamma, dt], float), desired)
        loop = kernels()["scalar_rk4"]
        chunk = max(1, (n - 1) // 20) if progress is not None else n - 1
        for start in range(0, n - 1, chunk):
            stop = min(n - 1, start + chunk)
            bad = loop(x, *args, states, taus, start, stop)
            if bad >= 0:
                self._diverged(bad, states[bad + 1], taus[bad : bad + 1], states, taus[:, None], q_d, dq_d, started)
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
        torques = taus[:, None]
        if not math.isfinite(tau):
            self._diverged(n - 1, states[-1], taus[-1:], states, torques, q_d, dq_d, started)
        if progress is not None:
            progress(n - 1, n - 1)
        return self._finish(self._result(states, torques, q_d, dq_d, n, started, completed=True))

    def _run_general(self, progress: Callable[[int, int], None] | None = None) -> Result:
        """The noisy / saturated continuous loop and the sampled (digital, ZOH) loop."""
        if (self.mode == "sampled" and self.adaptation_integrator == "euler" and getattr(self.controller, "jit", False)
                and self.controller.n_states > 0):  # (the compiled sampled loop is the adaptive one's)
            friction = self._uniform_plant_friction()
            if friction is not None:
                return self._run_compiled_sampled(progress, *friction)
        started = _time.perf_counter()
        nv = self.robot.nv
        controller = self.controller
        n, dt = self.n_samples, self.dt
        half = 0.5 * dt
        grid = np.arange(n) * dt
        q_d, dq_d, ddq_d = self.trajectory.sample(grid)
        sampled = self.mode == "sampled"
        m = self.control_steps
        noise_q, noise_dq, noise_tau = self._noise((n - 1) // m + 1 if sampled else n)
        limits = self.torque_limits if self.saturation else None
        bound = DIVERGENCE_BOUND

        x = np.concatenate([self.q0, self.dq0, controller.initial_state()])
        states = np.empty((n, x.size))
        torques = np.empty((n, nv))
        commands = np.empty((n, nv))
        self._commands = commands
        states[0] = x
        plant = self.plant
        phase_steps = plant.phase_steps[1:] + [n + 1]
        phase = 0
        forward = plant.dynamics[0].forward_dynamics
        controller.enter_phase(0)
        evaluate_into = controller.evaluate_into
        tau_cmd, tau_app, tau_scratch = np.empty(nv), np.empty(nv), np.empty(nv)
        meas_q, meas_dq = np.empty(nv), np.empty(nv)

        def measure(q, dq, i):
            if noise_q is not None:
                np.add(q, noise_q[i], out=meas_q)
            else:
                meas_q[...] = q
            if noise_dq is not None:
                np.add(dq, noise_dq[i], out=meas_dq)
            else:
                meas_dq[...] = dq
            return meas_q, meas_dq

        def actuate(i):
            tau_app[...] = tau_cmd
            if noise_tau is not None:
                np.multiply(tau_app, noise_tau[i], out=tau_app)
            if limits is not None:
                np.clip(tau_app, -limits, limits, out=tau_app)

        def check(k):
            if not (np.all(np.abs(x) <= bound) and np.all(np.abs(tau_cmd) <= bound)):
                self._diverged(k, x, tau_cmd, states, torques, q_d, dq_d, started, bound=bound)

        report_every = max(1, n // 200)
        if not sampled:
            mq_d, mdq_d, mddq_d = self.trajectory.sample(grid[:-1] + half)
            xs = np.empty_like(x)
            k1, k2, k3, k4 = (np.empty_like(x) for _ in range(4))

            def rhs(state, qd, dqd, ddqd, i, out):
                q, dq = state[:nv], state[nv : 2 * nv]
                mq, mdq = measure(q, dq, i)
                evaluate_into(mq, mdq, qd, dqd, ddqd, state[2 * nv :], tau_cmd, out[2 * nv :])
                actuate(i)
                out[:nv] = dq
                forward(q, dq, tau_app, out=out[nv : 2 * nv])

            for k in range(n - 1):
                while k >= phase_steps[phase]:
                    phase += 1
                    forward = plant.dynamics[phase].forward_dynamics
                    controller.enter_phase(phase)
                rhs(x, q_d[k], dq_d[k], ddq_d[k], k, k1)
                torques[k], commands[k] = tau_app, tau_cmd
                np.add(x, k1 * half, out=xs)
                rhs(xs, mq_d[k], mdq_d[k], mddq_d[k], k, k2)
                np.add(x, k2 * half, out=xs)
                rhs(xs, mq_d[k], mdq_d[k], mddq_d[k], k, k3)
                np.add(x, k3 * dt, out=xs)
                rhs(xs, q_d[k + 1], dq_d[k + 1], ddq_d[k + 1], k, k4)
                x += (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                tau_cmd[...] = commands[k]
                check(k)
                states[k + 1] = x
                if progress is not None and k % report_every == 0:
                    progress(k, n - 1)
            last = n - 1
        else:
            period = m * dt
            p_state = x[: 2 * nv]  # plant state view
            xi = x[2 * nv :]  # controller state view (held between samples)
            ps = np.empty(2 * nv)
            s1, s2, s3, s4 = (np.empty(2 * nv) for _ in range(4))
            rate, r2, r3, r4 = (np.empty(xi.size) for _ in range(4))
            stage = np.empty(xi.size)
            pending = np.empty(xi.size)

            def plant_rhs(state, out):
                out[:nv] = state[nv:]
                forward(state[:nv], state[nv:], tau_app, out=out[nv:])

            def control(k, i, integrate):
                mq, mdq = measure(p_state[:nv], p_state[nv:], i)
                evaluate_into(mq, mdq, q_d[k], dq_d[k], ddq_d[k], xi, tau_cmd, rate)
                actuate(i)
                if not integrate or xi.size == 0:
                    return
                if self.adaptation_integrator == "euler":
                    np.add(xi, period * rate, out=pending)
                    return
                # RK4 over the control period, measurements and desired motion frozen.
                np.add(xi, 0.5 * period * rate, out=stage)
                evaluate_into(mq, mdq, q_d[k], dq_d[k], ddq_d[k], stage, tau_scratch, r2)
                np.add(xi, 0.5 * period * r2, out=stage)
                evaluate_into(mq, mdq, q_d[k], dq_d[k], ddq_d[k], stage, tau_scratch, r3)
                np.add(xi, period * r3, out=stage)
                evaluate_into(mq, mdq, q_d[k], dq_d[k], ddq_d[k], stage, tau_scratch, r4)
                pending[...] = xi + (period / 6.0) * (rate + 2.0 * r2 + 2.0 * r3 + r4)

            for k in range(n - 1):
                while k >= phase_steps[phase]:
                    phase += 1
                    forward = plant.dynamics[phase].forward_dynamics
                    controller.enter_phase(phase)
                if k % m == 0:
                    control(k, k // m, True)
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
                    xi[...] = pending  # the new estimates take effect at the next sample
                check(k)
                states[k + 1] = x
                if progress is not None and k % report_every == 0:
                    progress(k, n - 1)
            last = n - 1
            if last % m != 0:  # between samples: the held torque
                torques[last], commands[last] = tau_app, tau_cmd
                if progress is not None:
                    progress(n - 1, n - 1)
                return self._finish(self._result(states, torques, q_d, dq_d, n, started, completed=True))
        # Torque at the last sample (a control instant).
        if sampled:
            control(last, last // m, False)
        else:
            mq, mdq = measure(x[:nv], x[nv : 2 * nv], last)
            evaluate_into(mq, mdq, q_d[last], dq_d[last], ddq_d[last], x[2 * nv :], tau_cmd, np.empty(x.size - 2 * nv))
            actuate(last)
        torques[last], commands[last] = tau_app, tau_cmd
        if not (np.all(np.abs(tau_cmd) <= bound)):
            self._diverged(last, x, tau_cmd, states, torques, q_d, dq_d, started, bound=bound)
        if progress is not None:
            progress(n - 1, n - 1)
        return self._finish(self._result(states, torques, q_d, dq_d, n, started, completed=True))

    def _finish(self, result: Result) -> Result:
        """Attach what the general loops logged (commanded torque) and the post-hoc diagnostics."""
        commands = getattr(self, "_commands", None)
        if commands is not None and not self._ideal:
            result.tau_command = commands[: len(result.time)].copy()
        if self.diagnostics:
            result.diagnostics = self.compute_diagnostics(result)
        return result

    def compute_diagnostics(self, result: Result, stride: float = 0.01) -> Diagnostics | None:
        r"""Post-hoc diagnostics of a run from its logged arrays (the hot loop is untouched).

        Every ``stride`` seconds: the excitation :math:`\int_{t-T_w}^{t} (YP)^T(YP)\,d\tau` of the
        adapted Slotine–Li regressor over the window :math:`T_w` (its smallest eigenvalue and
        condition number), the parameter error within the identifiable subspace
        :math:`\|K\tilde\theta\|` (base parameters of the robot) and within what this run
        excited (:math:`\|\Pi\tilde\theta\|`, :math:`\Pi` the projector on the row space of
        the run's stacked regressor), and the smallest eigenvalue of the pseudo-inertia of every
        adapted body (< 0: not a physical body). ``None`` for a non-adaptive controller.
        """
        from .identification import cached_base_parameters, row_space_projector
        from .physical import min_eigenvalue

        controller = self.controller
        if not isinstance(controller, SlotineLi) or result.theta_hat is None or len(result.time) < 2:
            return None
        param = controller.parameterization
        space = param.space
        step = max(1, int(round(stride / self.dt)))
        idx = np.arange(0, len(result.time), step)
        h = step * self.dt
        _, _, ddq_d = self.trajectory.sample(result.time[idx])
        lam = controller.gains.Lambda
        e, de = result.e[idx], result.dq[idx] - result.dq_d[idx]
        dq_r = result.dq_d[idx] - e @ lam.T
        ddq_r = ddq_d - de @ lam.T
        dyn = Dynamics.for_space(self.robot.model, space)
        p = param.size
        grams = np.empty((idx.size, p, p))
        K_D = controller.gains.K_D
        weighted = np.zeros((p, p))  # int (YP)^T K_D^-1 (YP) dt: the slow parameter dynamics
        rows = np.empty((idx.size, self.robot.nv, space.size))
        for j, k in enumerate(idx):
            full = dyn.slotine_li_regressor(result.q[k], result.dq[k], dq_r[j], ddq_r[j])
            rows[j] = full
            adapted = param.adapted_regressor(full)
            grams[j] = adapted.T @ adapted * h
            weighted += adapted.T @ np.linalg.solve(K_D, adapted) * h
        cumulative = np.cumsum(grams, axis=0)
        w = max(1, int(round(self.diagnostics_window / h)))
        windowed = cumulative.copy()
        windowed[w:] -= cumulative[:-w]
        eig = np.linalg.eigvalsh(windowed)
        lam_min = eig[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            cond = np.where(lam_min > 1e-12 * np.maximum(eig[:, -1], 1e-300), eig[:, -1] / lam_min, np.inf)
        # Parameter error in the full space, per logged sample.
        theta_hat_full = result.theta_hat[idx] @ param.basis.T + param.known
        truth_full = np.array(self.plant.theta)[result.phase[idx]]
        error_full = theta_hat_full - truth_full
        if param.kind == "base":
            K, rank = param.reading, param.size
        else:
            base = cached_base_parameters(self.robot, space, seed=self.seed)
            K, rank = base.K, base.rank
        identifiable = np.linalg.norm(error_full @ K.T, axis=1)
        projector = row_space_projector(rows.reshape(-1, space.size))
        excited = np.linalg.norm(error_full @ projector, axis=1)
        bodies, phys = (), None
        physical_note = "base parameters: a base vector is a representative of its class, not a physical body"
        if param.kind != "base":
            # Only bodies whose ten parameters are all estimated (the adapted coordinates determine
            # them): the pseudo-inertia of a body of which only combinations are estimated depends on
            # an arbitrary lift (the least-norm one of lumped), not on the estimates.
            adapted_bodies = [b for b in range(space.n_bodies)
                              if np.linalg.matrix_rank(param.basis[space.body_slice(b)]) == 10]
            bodies = tuple(space.body_names[b] for b in adapted_bodies)
            if adapted_bodies:
                phys = np.column_stack([min_eigenvalue(theta_hat_full[:, space.body_slice(b)]) for b in adapted_bodies])
                physical_note = None
            else:
                physical_note = "no body has all ten inertial parameters estimated (the others are not estimates of a body)"
        return Diagnostics(
            time=result.time[idx].copy(),
            window=self.diagnostics_window,
            excitation_min_eig=lam_min,
            excitation_cond=cond,
            identifiable_error=identifiable,
            excited_error=excited,
            base_rank=int(rank),
            excited_rank=int(round(np.trace(projector))),
            bodies=bodies,
            pseudo_inertia_min_eig=phys,
            information_matrix=weighted,
            physical_note=physical_note,
        )

    def _diverged(self, k, x, tau, states, torques, q_d, dq_d, started, bound=None):
        nv = self.robot.nv
        names = list(self.robot.joint_names)
        if bound is not None:
            ok = lambda v: np.isfinite(v) & (np.abs(v) <= bound)  # noqa: E731
        else:
            ok = np.isfinite
        if not ok(tau).all():
            quantity, index, time = "tau", int(np.flatnonzero(~ok(tau))[0]), k * self.dt
        else:
            bad = int(np.flatnonzero(~ok(x))[0])
            time = (k + 1) * self.dt
            if bad < nv:
                quantity, index = "q", bad
            elif bad < 2 * nv:
                quantity, index = "dq", bad - nv
            else:
                quantity, index = "theta_hat", bad - 2 * nv
                names = list(self.controller.parameter_names) or [str(i) for i in range(index + 1)]
        # Keep the samples whose state and torque are finite (sample k itself when only x_{k+1} is bad).
        count = max(1, k if quantity == "tau" else k + 1)
        partial = self._finish(self._result(states, torques, q_d, dq_d, count, started, completed=False))
        label = names[index] if index < len(names) else str(index)
        raise SimulationDiverged(time, quantity, label, partial, bound=bound)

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
            note = self._lyapunov_note(controller)
            if note is None:
                lyap = self._lyapunov(q, s, theta_hat - truth, phase, controller, states[:, 2 * nv + p :], theta_hat)
        else:
            note = f"not an adaptive controller ({controller.name})"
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
            V_note=note,
        )

    def _lyapunov_note(self, controller: SlotineLi) -> str | None:
        """Why V is not computed, or ``None`` when it is.

        V is the Lyapunov function only when the controller's model can equal the plant's in
        every payload phase, in the identifiable sense: directions of the parameters that the
        regressor never sees (zero torque at every state) do not count.
        """
        if not self.lyapunov:
            return "not requested (lyapunov=False)"
        note = getattr(self, "_lyapunov_reason", False)
        if note is not False:
            return note
        param = controller.parameterization
        note = None
        if not all(param.represents(t) for t in self.plant.theta):
            from .identification import cached_base_parameters

            null = cached_base_parameters(self.robot, param.space, seed=self.seed).null_basis
            for index, theta in enumerate(self.plant.theta):
                unexplained = param.unrepresented(theta, null)
                if unexplained:
                    when = self.plant.phase_steps[index] * self.dt
                    shown = ", ".join(unexplained[:5]) + (f" (+{len(unexplained) - 5} more)" if len(unexplained) > 5 else "")
                    note = (f"the controller's parameterization cannot represent the plant of payload phase {index} "
                            f"(from t = {when:g} s): {shown} differ from their held values in ways the torque shows")
                    break
        self._lyapunov_reason = note
        return note

    def _lyapunov(self, q, s, phi_error, phase, controller: SlotineLi, internal=None, phi_hat=None) -> np.ndarray:
        r""":math:`V = \tfrac12 s^T M(q) s + \tfrac12\tilde\phi^T\Gamma^{-1}\tilde\phi` per sample."""
        # 1/2 s^T M(q) s is the kinetic energy at velocity s: one O(n) pass instead of CRBA
        # plus two products (equal to rounding; armature included, as in CRBA's M).
        kinetic = np.empty(q.shape[0])
        energy = pin.computeKineticEnergy
        for index, dyn in enumerate(self.plant.dynamics):
            model, data = dyn.model, dyn.data
            rows = range(q.shape[0]) if len(self.plant.dynamics) == 1 else np.flatnonzero(phase == index)
            for k in rows:
                kinetic[k] = energy(model, data, q[k], s[k])
        return kinetic + controller.law.lyapunov_along(phi_error, internal, phi_hat)  # the law's own function


def simulate(robot: Robot, controller: Controller, trajectory: Trajectory, **kwargs) -> Result:
    """Build a :class:`Simulation` and run it (keyword arguments as for the class)."""
    return Simulation(robot, controller, trajectory, **kwargs).run()
