"""From a validated scenario file to runs, results and output files.

:func:`prepare` resolves everything against the robot (the second validation pass: frames,
joints, parameter names, shapes, gains and step) and returns a :class:`PreparedRun`;
:meth:`PreparedRun.execute` runs the controller and its baselines on the same plant and
trajectory; :func:`write_outputs` (from :mod:`adaptrack.outputs.run_outputs`) writes CSV, summary and plots
atomically; the section builders live in :mod:`adaptrack.scenario.assemble`.
"""

from __future__ import annotations

import time as _time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from adaptrack.control import Controller
from adaptrack.control.gains import Gains, StiffnessWarning
from adaptrack.control.registry import controller_entries, controller_entry
from adaptrack.errors import AdaptrackError, NameNotFound, SimulationDiverged, StiffnessError
from adaptrack.model.regressor import Dynamics
from adaptrack.model.robots import Robot, load_robot
from adaptrack.outputs.run_outputs import (
    summary,
)
from adaptrack.scenario.assemble import (
    pd_gains_of,
    resolve_controller,
    resolve_gains,
    resolve_payload,
    resolve_trajectory,
)
from adaptrack.scenario.assemble_plant import plant_models as phase_models, realism as realism_options, realism_field
from adaptrack.scenario.controller_schema import BaselineSpec
from adaptrack.scenario.files import ScenarioFile
from adaptrack.sim.results import Result
from adaptrack.sim.simulation import ScheduledPayload, Simulation

if TYPE_CHECKING:
    from adaptrack.sim.jobs import RunJobs
from adaptrack.control.trajectories import Trajectory

__all__ = [
    "PreparedRun",
    "RunOutcome",
    "check_sample_count",
    "prepare",
]


@dataclass
class PreparedRun:
    """Everything a run needs, resolved and checked.

    Attributes:
        file: The scenario file.
        robot: The nominal robot.
        payloads: The plant's payload schedule.
        trajectory: Desired motion.
        controllers: The controller under test first, then the baselines.
        simulations: One simulation per controller, same plant and trajectory.
        out_dir: Output folder.
        warnings: Messages from the checks (e.g. stiffness) to show the user.
        refine: Per simulation, ``refine(dt, duration)`` builds the same run with another step and
            duration (the integration-accuracy estimate), or ``None`` where it does not apply.
        out_source: Where ``out_dir`` came from, for messages (``--out``, ``outputs.folder``).
    """

    file: ScenarioFile
    robot: Robot
    payloads: tuple[ScheduledPayload, ...]
    trajectory: Trajectory
    controllers: list[Controller]
    simulations: list[Simulation]
    out_dir: Path
    warnings: list[str] = field(default_factory=list)
    refine: list = field(default_factory=list)
    out_source: str = "output folder"

    def execute(
        self,
        progress: Callable[[str, int, int], None] | None = None,
        on_result: Callable[[str, Result], None] | None = None,
        *,
        settle: bool = True,
        threads: int | None = None,
    ) -> RunOutcome:
        """Run every simulation; a diverged run is kept (partial) and the others still run.

        The simulations, and each controller's integration-accuracy estimate
        (:mod:`adaptrack.sim.accuracy`) once its run has ended, run side by side on ``threads``
        threads (:mod:`adaptrack.sim.jobs`); the results do not depend on it.

        Args:
            progress: ``progress(controller, done, total)`` during each simulation (from the
                thread that runs it).
            on_result: ``on_result(controller, result)`` on the calling thread as soon as each
                controller's simulation has ended, in order (the controller under test first):
                its logged signals and diagnostics are final, its integration-accuracy estimate
                comes later (:meth:`RunOutcome.settle`). E.g. to start drawing the figures that
                need only those results.
            settle: Wait for the estimates before returning (default). ``False``: return with
                the last estimates still being computed; :meth:`RunOutcome.settle` (called by
                :func:`summary` and :func:`write_outputs`) waits for them, so that e.g. the
                tables are written meanwhile.
            threads: Threads (default: the usable cores, at most the number of simulations;
                1: everything in turn on the calling thread).
        """
        from adaptrack.sim.jobs import RunJobs, default_threads

        jobs = RunJobs(default_threads(len(self.simulations)) if threads is None else threads)
        results: dict[str, Result] = {}
        diverged: dict[str, SimulationDiverged] = {}
        pending = {}
        started = _time.perf_counter()
        try:
            runs = [
                jobs.submit(partial(_simulate, sim, progress, exclusive=jobs.exclusive)) for sim in self.simulations
            ]
            for index, (sim, run) in enumerate(zip(self.simulations, runs)):
                name = sim.controller.name
                results[name], failure = run.result()
                if failure is not None:
                    diverged[name] = failure
                if on_result is not None:
                    on_result(name, results[name])
                pending[name] = jobs.submit(partial(self._accuracy, index, results[name], exclusive=jobs.exclusive))
            wall = _time.perf_counter() - started
        except BaseException:
            jobs.close(cancel=True)
            raise
        outcome = RunOutcome(self, results, diverged, wall, pending, jobs)
        if settle:
            outcome.settle()
        return outcome

    def _accuracy(self, index: int, result: Result, check=None, *, exclusive=None) -> dict:
        """The step-doubling estimate of :mod:`adaptrack.sim.accuracy` for simulation ``index`` (or why not)."""
        from adaptrack.sim.accuracy import integration_accuracy

        refine = self.refine[index] if index < len(self.refine) else None
        if isinstance(refine, str) or refine is None:
            return {"absent": refine or "not prepared from a scenario"}
        return integration_accuracy(refine, result, progress=check, exclusive=exclusive, floor=self.accuracy_floor())

    def accuracy_floor(self) -> tuple[float, float]:
        """The estimate's floors [rad, rad/s]: 1e-8 of the desired motion's amplitude in q and in q̇ (at least 1e-9)."""
        from adaptrack.sim.accuracy import ACCURACY_FLOOR
        from adaptrack.sim.results import motion_amplitude

        q_d, dq_d, _ = self.trajectory.sample(np.linspace(0.0, self.file.scenario.simulation.duration, 10_001))
        return (max(ACCURACY_FLOOR, 1e-8 * motion_amplitude(q_d)), max(ACCURACY_FLOOR, 1e-8 * motion_amplitude(dq_d)))


@dataclass
class RunOutcome:
    """Results of all controllers of one scenario."""

    prepared: PreparedRun
    results: dict[str, Result]
    diverged: dict[str, SimulationDiverged]
    wall_time: float

    _pending: dict = field(default_factory=dict, repr=False)
    _jobs: RunJobs | None = field(default=None, repr=False)

    def settle(self) -> RunOutcome:
        """Wait for the integration-accuracy estimates still being computed; attach them (``result.integration``).

        Raises what an estimate raised. Returns the outcome.
        """
        try:
            for name, future in self._pending.items():
                self.results[name].integration = future.result()
        finally:
            self.abandon()  # done (nothing left to stop), or an error: the rest stopped
        return self

    def abandon(self) -> None:
        """Stop the estimates still being computed (the run is aborted); they stay absent."""
        if self._jobs is not None:
            self._jobs.close(cancel=True)
        self._pending, self._jobs = {}, None

    @property
    def main(self) -> Result:
        """Result of the controller under test."""
        return self.results[self.prepared.controllers[0].name]

    @property
    def complete(self) -> bool:
        """Whether every run reached the end."""
        return not self.diverged

    def plot(self, which=None, *, max_points: int | None = None) -> dict:
        """The run's figures (:mod:`adaptrack.outputs.plots`) as matplotlib figures, for a notebook.

        Args:
            which: Figure stems (default: every one of :mod:`adaptrack.outputs.figures.registry` that applies).
            max_points: Points per series at most (default :data:`adaptrack.outputs.figure_spec.MAX_POINTS`).

        Returns:
            ``{stem: matplotlib.figure.Figure}``, in drawing order (the same figures as the PNGs).
        """
        from adaptrack.outputs.figure_spec import MAX_POINTS
        from adaptrack.outputs.plots import outcome_specs
        from adaptrack.outputs.render import render_matplotlib

        specs = outcome_specs(self, which or None, max_points or MAX_POINTS)
        return {spec.key: render_matplotlib(spec) for spec in specs}

    def report(self, path: str | Path, **options) -> Path:
        """Write the run's self-contained, offline ``report.html`` (:mod:`adaptrack.outputs.report`).

        Args:
            path: Output file.
            **options: As :func:`adaptrack.outputs.report.run_report_html` (``points``, ``animation``,
                ``fps``).

        Returns:
            The path written.
        """
        from adaptrack.outputs.report import write_run_report

        return write_run_report(self, path, summary(self), **options)


def _simulate(sim: Simulation, progress, check, *, exclusive=None) -> tuple[Result, SimulationDiverged | None]:
    """One simulation as a job of :class:`~adaptrack.sim.jobs.RunJobs`: ``(result, divergence or None)``."""
    from adaptrack.sim.jobs import progress_with_check

    name = sim.controller.name
    callback = (lambda done, total: progress(name, done, total)) if progress else None
    try:
        return sim.run(progress_with_check(check, callback), exclusive=exclusive), None
    except SimulationDiverged as exc:
        return exc.result, exc


# ----------------------------------------------------------------------------------------------
# prepare: the second validation pass
# ----------------------------------------------------------------------------------------------


def prepare(file: ScenarioFile, out_dir: str | Path | None = None, *, optimize: bool = True) -> PreparedRun:
    """Resolve a scenario against its robot and check everything that needs the robot.

    ``optimize=False`` (what ``adaptrack check`` does) defers a Fourier ``optimize`` trajectory's
    optimisation to the run: its starting guess stands in (see
    :func:`~adaptrack.scenario.assemble.resolve_trajectory`).

    Raises:
        ScenarioError: Naming the file, the field and the allowed values.
    """
    sc = file.scenario
    err = file.error
    spec = sc.robot
    try:
        robot = load_robot(
            spec.name if spec.name is not None else cast(str, spec.urdf),  # the schema requires one
            spec.locked_joints,
            lock_positions=spec.lock_positions or None,
            base_dir=file.base_dir,
            end_effector=spec.end_effector,
        )
    except NameNotFound as exc:
        field_name = {
            "robot": "robot.name",
            "joint": "robot.locked_joints",
            "locked joint": "robot.lock_positions",
            "frame": "robot.end_effector",
        }.get(exc.kind, "robot")
        raise err(field_name, str(exc)) from None
    except AdaptrackError as exc:
        raise err("robot.urdf" if spec.urdf else "robot.name", str(exc)) from None
    nv = robot.nv
    robot.set_gravity(sc.simulation.gravity)  # before any model is derived: plant, controllers, regressor
    check_sample_count(file, nv)

    payloads = tuple(resolve_payload(file, robot, i) for i in range(len(sc.payloads)))
    trajectory = resolve_trajectory(file, nv, robot, optimize=optimize)
    q0 = _vector(file, "robot.initial_q", spec.initial_q, nv)
    dq0 = _vector(file, "robot.initial_dq", spec.initial_dq, nv)
    # The start on the desired trajectory unless the scenario sets it (each of q0, dq0 apart): no
    # start-up transient in the metrics that the controllers did not cause.
    start_q, start_dq, _ = trajectory.evaluate(0.0)
    if q0 is None:
        q0 = np.array(start_q, dtype=float)
    if dq0 is None:
        dq0 = np.array(start_dq, dtype=float)
    dynamics = Dynamics(robot.model)
    gains = resolve_gains(file, nv, dynamics.mass_matrix(q0))
    messages: list[str] = []

    plant_models = phase_models(file, robot, payloads)
    spec_gains = sc.controller.gains
    main_pd = None
    if spec_gains.K_p is not None:
        if not controller_entry(sc.controller.type).takes_pd_gains:
            takers = sorted(name for name, entry in controller_entries().items() if entry.takes_pd_gains)
            raise err(
                "controller.gains.K_p",
                f"K_p, K_v apply to {', '.join(takers[:-1])} and {takers[-1]}, not '{sc.controller.type}'",
            )
        main_pd = pd_gains_of(file, "controller.gains", spec_gains.K_p, spec_gains.K_v, nv)
    main = resolve_controller(
        file,
        robot,
        payloads,
        gains,
        sc.controller.type,
        sc.controller.model,
        "controller.model",
        plant_models,
        q0,
        main_pd,
    )
    controllers: list[Controller] = [main]
    for i, entry in enumerate(sc.compare):
        kind, label = (entry, entry) if isinstance(entry, str) else (entry.type, entry.name or entry.type)
        model = "nominal" if isinstance(entry, str) else entry.model
        if isinstance(entry, str) and kind == sc.controller.type and sc.controller.model == "nominal":
            raise err(f"compare.{i}", f"'{kind}' is already the controller under test")
        if label in [c.name for c in controllers]:
            raise err(f"compare.{i}", f"'{label}' listed twice (give the entry a 'name')")
        pd = None
        if isinstance(entry, BaselineSpec) and entry.gains is not None:
            pd = pd_gains_of(file, f"compare.{i}.gains", entry.gains.K_p, entry.gains.K_v, nv)
        controllers.append(
            resolve_controller(
                file, robot, payloads, gains, kind, model, f"compare.{i}.model", plant_models, q0, pd, name=label
            )
        )

    realism = realism_options(file, robot)
    simulations = []
    for controller in controllers:
        try:
            simulations.append(
                Simulation(
                    robot,
                    controller,
                    trajectory,
                    dt=sc.simulation.dt,
                    duration=sc.simulation.duration,
                    payloads=payloads,
                    q0=q0,
                    dq0=dq0,
                    check_stiffness=False,
                    **realism,
                )
            )
        except AdaptrackError as exc:
            raise err(realism_field(str(exc)), str(exc)) from None
    refine = [_refiner(file, robot, sim.controller, trajectory, payloads, q0, dq0, realism) for sim in simulations]
    messages += _step_checks(file, simulations, trajectory, q0, dq0, refine)
    messages += _sampling_warnings(file, dynamics.mass_matrix(q0), gains)
    if sc.outputs.lesson_csv and (nv != 1 or main.n_states == 0):
        raise err("outputs.lesson_csv", "the lesson layout needs a 1-DOF robot and an adaptive controller")
    if out_dir is not None:
        out_source = "--out"
    elif sc.outputs.folder is not None:
        out_source = f"{file.path}: outputs.folder"
    else:
        out_source = "output folder (default out/<name>)"
    return PreparedRun(
        file,
        robot,
        payloads,
        trajectory,
        controllers,
        simulations,
        _out_dir(file, out_dir),
        messages,
        refine,
        out_source,
    )


def _refiner(file: ScenarioFile, robot, controller, trajectory, payloads, q0, dq0, realism):
    """``refine(dt, duration)`` -> the same simulation with another step (or the reason it does not apply)."""
    if not file.scenario.outputs.diagnostics:
        return "outputs.diagnostics is false"
    if realism.get("plant") is not None:
        model = realism["plant"]
        return f"the plant is {model.label}, which integrates with its own scheme (plant.engine: {model.engine})"
    options = {**realism, "diagnostics": False}

    def refine(dt: float, duration: float) -> Simulation:
        return Simulation(
            robot,
            controller,
            trajectory,
            dt=dt,
            duration=duration,
            payloads=payloads,
            q0=q0,
            dq0=dq0,
            check_stiffness=False,
            lyapunov=False,
            **options,
        )

    return refine


def _step_checks(file: ScenarioFile, simulations, trajectory, q0, dq0, refine) -> list[str]:
    """The RK4 step against each controller's closed loop along the run (every payload phase).

    Refuses (``controller.gains.K_D`` or ``compare.<i>``) when RK4 is unstable for a damped mode
    anywhere along the run, naming the step that works. Returns stiffness warnings only for the
    controllers whose run gets no integration-accuracy estimate (``refine`` a reason string):
    the others' accuracy is measured after the run (:mod:`adaptrack.sim.accuracy`).
    """
    from adaptrack.sim.step_check import check_closed_loop_step

    sim_spec = file.scenario.simulation
    dt = sim_spec.dt
    messages = []
    for i, sim in enumerate(simulations):
        where = "controller.gains" if i == 0 else f"compare.{i - 1}"
        estimated = i < len(refine) and callable(refine[i])
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", StiffnessWarning)
            try:
                check_closed_loop_step(
                    dt,
                    sim.controller,
                    sim.plant,
                    trajectory,
                    q0,
                    dq0,
                    duration=sim_spec.duration,
                    warn=not estimated,
                    context=sim.controller.name,
                )
            except StiffnessError as exc:
                raise file.error("controller.gains.K_D" if i == 0 else where, f"{exc} (simulation.dt = {dt})") from None
        messages += [f"{file.path}: {where}: {w.message}" for w in caught]
    return messages


#: Logged float64 values per sample and joint of every run (q, dq, q_d, dq_d, e, s, tau).
_LOGGED_PER_JOINT = 7


def check_sample_count(file: ScenarioFile, nv: int) -> None:
    """Refuse a run logging more than ``simulation.max_samples`` samples (default 4 000 000).

    The message gives a lower bound on the memory the logged signals need: per controller and
    sample, the time and seven float64 per joint (estimates, the Lyapunov function and
    diagnostics come on top).

    Raises:
        ScenarioError: On ``simulation.duration`` (or ``simulation.max_samples`` when it was
            given and is exceeded).
    """
    from adaptrack.scenario.schema import DEFAULT_MAX_SAMPLES

    sim = file.scenario.simulation
    cap = DEFAULT_MAX_SAMPLES if sim.max_samples is None else sim.max_samples
    n = sim.n_samples
    if n <= cap:
        return
    runs = 1 + len(file.scenario.compare)
    gib = n * runs * 8 * (1 + _LOGGED_PER_JOINT * nv) / 2**30
    field_name = "simulation.max_samples" if sim.max_samples is not None else "simulation.duration"
    raise file.error(
        field_name,
        f"duration / dt + 1 = {n} samples, over the cap of {cap} (simulation.max_samples); the logged signals "
        f"would need at least {gib:.3g} GiB ({runs} run(s), {nv} joints); use a larger dt or a shorter duration, "
        f"or raise simulation.max_samples explicitly",
    )


def _sampling_warnings(file: ScenarioFile, mass_matrix: np.ndarray, gains: Gains) -> list[str]:
    """Sampled mode: warn when the control period is long for the gains (T_c * lambda_max > 0.5)."""
    sim = file.scenario.simulation
    if sim.mode != "sampled":
        return []
    rate = max(
        float(np.max(np.real(np.linalg.eigvals(np.linalg.solve(mass_matrix, gains.K_D))))),
        float(np.max(np.linalg.eigvalsh(gains.Lambda))),
    )
    assert sim.control_rate is not None  # required in the sampled mode (SimulationSpec)
    ratio = rate / sim.control_rate
    if ratio <= 0.5:
        return []
    verdict = "the sampled loop is likely unstable" if ratio > 2.0 else "expect degraded tracking"
    return [
        f"{file.path}: simulation.control_rate: T_c * lambda_max(M^-1 K_D, Lambda) = {ratio:.3g} > 0.5 at "
        f"{sim.control_rate:g} Hz: {verdict} (use >= {2 * rate:.3g} Hz, or lower K_D)"
    ]


def _out_dir(file: ScenarioFile, override: str | Path | None) -> Path:
    if override is not None:
        return Path(override).expanduser().resolve()
    folder = file.scenario.outputs.folder
    if folder is None:
        return (Path.cwd() / "out" / file.name).resolve()
    path = Path(folder).expanduser()
    return (path if path.is_absolute() else file.base_dir / path).resolve()


def _vector(file: ScenarioFile, field_name: str, value, n: int) -> np.ndarray | None:
    if value is None:
        return None
    array = np.asarray(value, dtype=float)
    if array.shape != (n,):
        raise file.error(field_name, f"expected {n} values (one per joint), got {array.size}")
    if not np.all(np.isfinite(array)):
        raise file.error(field_name, "values must be finite")
    return array
