r"""Closed-loop simulation: fixed-step RK4 on :math:`x = [q, \dot q, \hat\phi]` (continuous mode).

The plant is Pinocchio's forward dynamics (ABA) on the *true* model — the nominal URDF plus the
payloads attached at the time — with the joint viscous friction applied. Controller states
(the estimates) are integrated jointly with the plant, exactly as the lesson's programs do.

Payload events (attach at ``t_on``, detach at ``t_off``) take effect at the first step boundary
at or after the event time, so that RK4 never integrates across a jump of the plant
(:class:`~adaptrack.engines.plant.Plant`).

Which loop integrates it is an *engine*'s job (:mod:`adaptrack.engines`): ``engine="auto"``
(default) takes the fastest usable engine whose plan applies to the controller's declaration,
``engine="reference"`` the NumPy reference loop, which runs every controller; the others
agree with it to rounding (tests hold them at 1e-12). This class checks the inputs, builds the
engine's :class:`~adaptrack.engines.Problem` and turns the logged arrays into a
:class:`~adaptrack.sim.results.Result`.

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
from contextlib import nullcontext

import numpy as np

from adaptrack.control import Controller, SlotineLi
from adaptrack.control.trajectories import Trajectory
from adaptrack.engines import Plan, Plant, Problem, ScheduledPayload, choose, engine as engine_named
from adaptrack.engines.registry import mark_first_loop
from adaptrack.errors import InvalidParameter
from adaptrack.model.parameters import DEFAULT_COULOMB_EPSILON
from adaptrack.model.robots import Robot
from adaptrack.sim.results import Diagnostics, Result
from adaptrack.sim.run_result import raise_diverged, result_of_run

__all__ = ["DIVERGENCE_BOUND", "Plant", "ScheduledPayload", "Simulation", "simulate"]

#: |state| above which the noisy / sampled loops report divergence.
DIVERGENCE_BOUND = 1e8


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
        check_stiffness: Check dt against the fastest modes of this closed loop along the run
            (the desired trajectory sampled, the plant of every payload phase, this controller
            with its initial estimates and at the truth), warn / refuse: see
            :func:`~adaptrack.sim.step_check.check_closed_loop_step`.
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
        diagnostics: Compute the post-hoc diagnostics (:class:`~adaptrack.sim.results.Diagnostics`).
        diagnostics_window: Sliding window [s] of the excitation diagnostic.
        plant: The plant that integrates the arm: ``None`` for Pinocchio's (ABA, RK4 by the
            engines), or a plant model (:mod:`adaptrack.engines.plants`), e.g.
            :class:`~adaptrack.engines.mujoco_plant.MujocoSettings` to run it in MuJoCo (the
            sampled mode only: the controller through its step API; ``dt`` is the logging step, a
            whole number of MuJoCo timesteps); then only that plant's engine runs it.
        engine: ``"auto"`` or an engine's name (:func:`adaptrack.engines.engine_names`);
            settable later (:attr:`engine`).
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
        plant=None,
        engine: str = "auto",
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
        self._configure_realism(mode, control_rate, adaptation_integrator, saturation, sensor_noise, torque_noise, seed)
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
        if engine != "auto":
            engine_named(engine)  # an unknown name fails here, listing the known ones
        self.engine = engine
        self.last_plan: Plan | None = None  # the plan of the last run()
        self.plant_model, self.external_plant, self.step_timing = plant, None, None
        if plant is not None:
            self.plant_model, self.external_plant = plant.bind(self)
        if check_stiffness:  # the closed loop actually simulated: plant per phase, this controller
            from adaptrack.sim.step_check import check_closed_loop_step

            self.step_report = check_closed_loop_step(
                self.dt,
                controller,
                self.plant,
                trajectory,
                self.q0,
                self.dq0,
                duration=self.duration,
                context=controller.name,
            )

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

    def problem(self) -> Problem:
        """The run as the engines see it (noise drawn; the desired motion sampled by chunks on demand)."""
        n, dt = self.n_samples, self.dt
        sampled = self.mode == "sampled"
        noise = self._noise((n - 1) // self.control_steps + 1 if sampled else n) if not self._ideal else (None,) * 3
        return Problem(
            self.controller,
            self.plant,
            self.trajectory,
            tuple(self.robot.joint_names),
            dt,
            n,
            self.q0,
            self.dq0,
            mode=self.mode,
            control_steps=self.control_steps,
            control_rate=self.control_rate,
            adaptation_integrator=self.adaptation_integrator,
            torque_limits=self.torque_limits if self.saturation else None,
            noise=noise,
            ideal=self._ideal,
            bound=None if self._ideal else DIVERGENCE_BOUND,
            external_plant=self.external_plant,
        )

    @property
    def plan(self) -> Plan:
        """The engine's plan for this run under :attr:`engine` (which engine, which loop, why)."""
        return choose(self.problem(), self.engine)[1]

    def run(self, progress: Callable[[int, int], None] | None = None, *, exclusive=None) -> Result:
        """Integrate the closed loop on :attr:`engine` (``"auto"``: the best usable one).

        Args:
            progress: Called as ``progress(done_steps, total_steps)`` now and then.
            exclusive: A lock held while the loop runs on an engine that holds the GIL
                (``releases_gil`` false), so that such loops started side by side
                (:mod:`adaptrack.sim.jobs`) run one at a time.

        Returns:
            The :class:`~adaptrack.sim.results.Result`.

        Raises:
            SimulationDiverged: On the first non-finite state or torque (or beyond
                :data:`DIVERGENCE_BOUND` in the noisy / sampled modes); its ``result`` holds
                the samples up to the last finite one (``completed`` is False).
        """
        started = _time.perf_counter()
        problem = self.problem()
        engine, plan = choose(problem, self.engine)
        hold = exclusive if exclusive is not None and not engine.releases_gil else nullcontext()
        # A diverging run overflows before the check catches it: report the divergence (time,
        # quantity, joint), not numpy's overflow warnings.
        with hold, np.errstate(over="ignore", invalid="ignore"):
            outcome = engine.run(problem, plan, progress)
        mark_first_loop()  # (ADAPTRACK_FIRST_STEP_FILE: the benchmark's time to the first step)
        self.last_plan = plan
        self.step_timing = outcome.info.get("step_timing")
        self._commands = outcome.commands
        n = self.n_samples
        states, torques = outcome.states, outcome.torques
        if outcome.divergence is not None:
            d = outcome.divergence
            raise_diverged(self, d.k, d.x, d.tau, states, torques, started, bound=d.bound)
        return self.finish(result_of_run(self, states, torques, n, started, completed=True))

    def finish(self, result: Result) -> Result:
        """``result`` with the commanded torque (realistic plants) and the diagnostics attached."""
        if self._commands is not None:
            result.tau_command = self._commands[: len(result.time)]  # the log itself, not a copy
        if self.diagnostics:
            result.diagnostics = self.compute_diagnostics(result)
        return result

    def compute_diagnostics(self, result: Result, stride: float = 0.01) -> Diagnostics | None:
        """Post-hoc diagnostics of ``result`` every ``stride`` [s].

        See :func:`adaptrack.sim.diagnostics.compute_diagnostics`.
        """
        from adaptrack.sim.diagnostics import compute_diagnostics

        return compute_diagnostics(self, result, stride)


def simulate(robot: Robot, controller: Controller, trajectory: Trajectory, **kwargs) -> Result:
    """Build a :class:`Simulation` and run it (keyword arguments as for the class)."""
    return Simulation(robot, controller, trajectory, **kwargs).run()
