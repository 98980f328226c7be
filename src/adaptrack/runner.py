"""From a validated scenario file to runs, results and output files.

:func:`prepare` resolves everything against the robot (the second validation pass: frames,
joints, parameter names, shapes, gains and step) and returns a :class:`PreparedRun`;
:meth:`PreparedRun.execute` runs the controller and its baselines on the same plant and
trajectory; :func:`write_outputs` (from :mod:`adaptrack.run_outputs`) writes CSV, summary and plots
atomically; the section builders live in :mod:`adaptrack.assemble`.
"""

from __future__ import annotations

import time as _time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .assemble import pd_gains_of, resolve_controller, resolve_gains, resolve_payload, resolve_trajectory
from .controllers import Controller
from .errors import AdaptrackError, InvalidParameter, NameNotFound, SimulationDiverged, StiffnessError
from .gains import Gains, StiffnessWarning, check_step
from .regressor import Dynamics
from .results import Result
from .robots import Robot, load_robot
from .run_outputs import (
    csv_name,
    estimate_output_bytes,
    lesson_csv,
    open_run_folder,
    phase_table,
    summary,
    write_outputs,
)
from .scenario import ScenarioFile
from .scenario_schema import BaselineSpec
from .simulation import Plant, ScheduledPayload, Simulation
from .trajectories import Trajectory

__all__ = [
    "PreparedRun",
    "RunOutcome",
    "check_sample_count",
    "csv_name",
    "estimate_output_bytes",
    "lesson_csv",
    "open_run_folder",
    "phase_table",
    "prepare",
    "summary",
    "write_outputs",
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

    def execute(self, progress: Callable[[str, int, int], None] | None = None,
                on_result: Callable[[str, Result], None] | None = None) -> RunOutcome:
        """Run every simulation; a diverged run is kept (partial) and the others still run.

        Args:
            progress: ``progress(controller, done, total)`` during each simulation.
            on_result: ``on_result(controller, result)`` as soon as each controller's
                simulation has ended (in order: the controller under test first): its logged
                signals and diagnostics are final, its integration-accuracy estimate is added
                after the call. E.g. to start drawing the figures that need only those results.
        """
        results: dict[str, Result] = {}
        diverged: dict[str, SimulationDiverged] = {}
        started = _time.perf_counter()
        for index, sim in enumerate(self.simulations):
            name = sim.controller.name
            callback = (lambda done, total, _n=name: progress(_n, done, total)) if progress else None
            try:
                results[name] = sim.run(callback)
            except SimulationDiverged as exc:
                results[name] = exc.result
                diverged[name] = exc
            if on_result is not None:
                on_result(name, results[name])
            results[name].integration = self._accuracy(index, results[name])
        return RunOutcome(self, results, diverged, _time.perf_counter() - started)

    def _accuracy(self, index: int, result: Result) -> dict:
        """The step-doubling estimate of :mod:`adaptrack.accuracy` for simulation ``index`` (or why not)."""
        from .accuracy import integration_accuracy

        refine = self.refine[index] if index < len(self.refine) else None
        if isinstance(refine, str) or refine is None:
            return {"absent": refine or "not prepared from a scenario"}
        return integration_accuracy(refine, result)


@dataclass
class RunOutcome:
    """Results of all controllers of one scenario."""

    prepared: PreparedRun
    results: dict[str, Result]
    diverged: dict[str, SimulationDiverged]
    wall_time: float

    @property
    def main(self) -> Result:
        """Result of the controller under test."""
        return self.results[self.prepared.controllers[0].name]

    @property
    def complete(self) -> bool:
        """Whether every run reached the end."""
        return not self.diverged

    def plot(self, which=None, *, max_points: int | None = None) -> dict:
        """The run's figures (:mod:`adaptrack.plots`) as matplotlib figures, for a notebook.

        Args:
            which: Figure stems (default: all of :data:`adaptrack.plots.ALL_PLOTS` that apply).
            max_points: Points per series at most (default :data:`adaptrack.plots.MAX_POINTS`).

        Returns:
            ``{stem: matplotlib.figure.Figure}``, in drawing order (the same figures as the PNGs).
        """
        from .plots import ALL_PLOTS, MAX_POINTS, outcome_specs, render_matplotlib

        specs = outcome_specs(self, which or ALL_PLOTS, max_points or MAX_POINTS)
        return {spec.key: render_matplotlib(spec) for spec in specs}

    def report(self, path: str | Path, **options) -> Path:
        """Write the run's self-contained, offline ``report.html`` (:mod:`adaptrack.report`).

        Args:
            path: Output file.
            **options: As :func:`adaptrack.report.run_report_html` (``points``, ``animation``,
                ``fps``).

        Returns:
            The path written.
        """
        from .report import write_run_report

        return write_run_report(self, path, summary(self), **options)


# ----------------------------------------------------------------------------------------------
# prepare: the second validation pass
# ----------------------------------------------------------------------------------------------


def prepare(file: ScenarioFile, out_dir: str | Path | None = None, *, optimize: bool = True) -> PreparedRun:
    """Resolve a scenario against its robot and check everything that needs the robot.

    ``optimize=False`` (what ``adaptrack check`` does) defers a Fourier ``optimize`` trajectory's
    optimisation to the run: its starting guess stands in (see
    :func:`~adaptrack.assemble.resolve_trajectory`).

    Raises:
        ScenarioError: Naming the file, the field and the allowed values.
    """
    sc = file.scenario
    err = file.error
    spec = sc.robot
    try:
        robot = load_robot(
            spec.name if spec.name is not None else spec.urdf,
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
    if q0 is None:
        q0 = trajectory.evaluate(0.0)[0]
    dynamics = Dynamics(robot.model)
    gains = resolve_gains(file, nv, dynamics.mass_matrix(q0))
    messages: list[str] = []

    plant_models = _plant_models(file, robot, payloads)
    spec_gains = sc.controller.gains
    main_pd = None
    if spec_gains.K_p is not None:
        if sc.controller.type not in ("computed_torque", "pd", "pd_gravity"):
            raise err("controller.gains.K_p", f"K_p, K_v apply to computed_torque, pd and pd_gravity, not '{sc.controller.type}'")
        main_pd = pd_gains_of(file, "controller.gains", spec_gains.K_p, spec_gains.K_v, nv)
    main = resolve_controller(file, robot, payloads, gains, sc.controller.type, sc.controller.model, "controller.model",
                              plant_models, q0, main_pd)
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
        controllers.append(resolve_controller(file, robot, payloads, gains, kind, model, f"compare.{i}.model",
                                              plant_models, q0, pd, name=label))

    realism = _realism(file, robot)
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
            raise err(_realism_field(str(exc)), str(exc)) from None
    messages += _step_checks(file, simulations, trajectory, q0, dq0)
    refine = [_refiner(file, robot, sim.controller, trajectory, payloads, q0, dq0, realism) for sim in simulations]
    messages += _sampling_warnings(file, dynamics.mass_matrix(q0), gains)
    if sc.outputs.lesson_csv and (nv != 1 or main.n_states == 0):
        raise err("outputs.lesson_csv", "the lesson layout needs a 1-DOF robot and an adaptive controller")
    if out_dir is not None:
        out_source = "--out"
    elif sc.outputs.folder is not None:
        out_source = f"{file.path}: outputs.folder"
    else:
        out_source = "output folder (default out/<name>)"
    return PreparedRun(file, robot, payloads, trajectory, controllers, simulations, _out_dir(file, out_dir), messages,
                       refine, out_source)


def _refiner(file: ScenarioFile, robot, controller, trajectory, payloads, q0, dq0, realism):
    """``refine(dt, duration)`` -> the same simulation with another step (or the reason it does not apply)."""
    if not file.scenario.outputs.diagnostics:
        return "outputs.diagnostics is false"
    if realism.get("mujoco") is not None:
        return "the MuJoCo plant integrates with its own scheme (plant.engine: mujoco)"
    options = {**realism, "diagnostics": False}

    def refine(dt: float, duration: float) -> Simulation:
        return Simulation(robot, controller, trajectory, dt=dt, duration=duration, payloads=payloads, q0=q0, dq0=dq0,
                          check_stiffness=False, lyapunov=False, **options)

    return refine


def _step_checks(file: ScenarioFile, simulations, trajectory, q0, dq0) -> list[str]:
    """The RK4 step against each controller's closed loop on the plant (every payload phase).

    Refuses (``controller.gains.K_D`` or ``compare.<i>``) when RK4 is unstable for a damped mode,
    and returns the warnings of the too-coarse ones.
    """
    from .step_check import check_closed_loop_step

    dt = file.scenario.simulation.dt
    messages = []
    for i, sim in enumerate(simulations):
        where = "controller.gains" if i == 0 else f"compare.{i - 1}"
        start_dq = np.zeros_like(q0) if dq0 is None else dq0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", StiffnessWarning)
            try:
                check_closed_loop_step(dt, sim.controller, sim.plant, trajectory, q0, start_dq, context=sim.controller.name)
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
    from .scenario_schema import DEFAULT_MAX_SAMPLES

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


def _plant_models(file: ScenarioFile, robot: Robot, payloads) -> tuple:
    """The plant's true model of each payload phase (what ``model: true`` believes)."""
    realism = _realism(file, robot)
    try:
        plant = Plant(robot, payloads, file.scenario.simulation.dt, coulomb=realism["coulomb"],
                      coulomb_epsilon=realism["coulomb_epsilon"], armature=realism["armature"])
    except AdaptrackError as exc:
        raise file.error(_realism_field(str(exc)), str(exc)) from None
    return tuple(dyn.model for dyn in plant.dynamics)


def _realism(file: ScenarioFile, robot: Robot) -> dict:
    """Simulation keywords of the ``plant``, ``simulation`` (mode) and ``outputs.diagnostics`` sections."""
    sc = file.scenario
    plant, sim = sc.plant, sc.simulation
    nv = robot.nv
    for key in ("coulomb", "armature", "damping", "frictionloss"):
        value = getattr(plant, key)
        if value is not None and not isinstance(value, str):
            if len(value) != nv:
                raise file.error(f"plant.{key}", f"expected {nv} values (one per joint), got {len(value)}")
            if any(v < 0 for v in value):
                raise file.error(f"plant.{key}", f"values must be >= 0, got {value}")
    if plant.saturation:
        limits = np.asarray(robot.model.effortLimit, float)
        if not np.all((limits > 0) & np.isfinite(limits)):
            raise file.error("plant.saturation", f"needs positive URDF effort limits on every joint, got {limits.tolist()}")
    noise = plant.sensor_noise
    options = {
        "mode": sim.mode,
        "control_rate": sim.control_rate,
        "adaptation_integrator": sim.adaptation_integrator,
        "saturation": plant.saturation,
        "sensor_noise": None if noise is None else (noise.q, noise.dq),
        "torque_noise": plant.torque_noise,
        "seed": sc.seed,
        "coulomb": plant.coulomb if plant.coulomb is None or isinstance(plant.coulomb, str) else np.asarray(plant.coulomb, float),
        "coulomb_epsilon": plant.coulomb_smoothing,
        "armature": None if plant.armature is None else np.asarray(plant.armature, float),
        "diagnostics": sc.outputs.diagnostics,
        "diagnostics_window": sc.outputs.diagnostics_window,
    }
    if plant.engine == "mujoco":
        options.update(_mujoco_options(file, robot, options))
    return options


def _mujoco_options(file: ScenarioFile, robot: Robot, options: dict) -> dict:
    """The MuJoCo plant's settings (``plant.engine: mujoco``), the controller sampled.

    The controller runs at ``simulation.control_rate``, or at 1/``simulation.dt`` when the
    scenario is continuous (``dt`` is then the control period and the logging step); MuJoCo steps
    at ``plant.timestep`` (default ``dt``). ``plant.coulomb`` becomes MuJoCo's ``frictionloss``
    (its exact dry friction; the Pinocchio plant's tanh smoothing does not apply).
    """
    from .mujoco_plant import MujocoSettings

    plant, sim = file.scenario.plant, file.scenario.simulation
    frictionloss = plant.frictionloss
    if plant.coulomb is not None:
        frictionloss = np.asarray(robot.model.friction, float) if plant.coulomb == "urdf" else plant.coulomb
    timestep = float(plant.timestep) if plant.timestep is not None else float(sim.dt)
    ratio = sim.dt / timestep
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        raise file.error("plant.timestep", f"{timestep:g} s must divide simulation.dt = {sim.dt:g} s "
                         f"(choose dt / k, e.g. {sim.dt / 2:g})")
    settings = MujocoSettings(
        integrator=plant.integrator or "implicitfast",
        timestep=timestep,
        armature=None if plant.armature is None else tuple(plant.armature),
        damping=None if plant.damping is None else tuple(plant.damping),
        frictionloss=None if frictionloss is None else tuple(float(v) for v in frictionloss),
        ctrlrange=True if plant.ctrlrange is None else plant.ctrlrange,
        contacts=bool(plant.contacts),
    )
    if plant.saturation and not settings.ctrlrange:
        raise file.error("plant.ctrlrange", "plant.saturation needs the motors' ctrlrange (true)")
    return {
        "mode": "sampled",
        "control_rate": sim.control_rate if sim.mode == "sampled" else 1.0 / float(sim.dt),
        "saturation": False,  # MuJoCo's ctrlrange clips
        "coulomb": None,
        "mujoco": settings,
    }


def _realism_field(message: str) -> str:
    for key, field_name in (("control period", "simulation.control_rate"), ("control_rate", "simulation.control_rate"),
                            ("coulomb", "plant.coulomb"), ("armature", "plant.armature"),
                            ("saturation", "plant.saturation"), ("diagnostics", "outputs.diagnostics_window")):
        if key in message:
            return field_name
    return "simulation"


def _sampling_warnings(file: ScenarioFile, mass_matrix: np.ndarray, gains: Gains) -> list[str]:
    """Sampled mode: warn when the control period is long for the gains (T_c * lambda_max > 0.5)."""
    sim = file.scenario.simulation
    if sim.mode != "sampled":
        return []
    rate = max(
        float(np.max(np.real(np.linalg.eigvals(np.linalg.solve(mass_matrix, gains.K_D))))),
        float(np.max(np.linalg.eigvalsh(gains.Lambda))),
    )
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
