"""From a validated scenario file to runs, results and output files.

:func:`prepare` resolves everything against the robot (the second validation pass: frames,
joints, parameter names, shapes, gains and step) and returns a :class:`PreparedRun`;
:meth:`PreparedRun.execute` runs the controller and its baselines on the same plant and
trajectory; :func:`write_outputs` writes CSV, summary and plots atomically.
"""

from __future__ import annotations

import difflib
import importlib.metadata
import json
import math
import platform
import sys
import time as _time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .adaptation import Composite, Gradient, PhysicallyConsistent, Robust, body_groups
from .controllers import ComputedTorque, Controller, PDGravity, SlotineLi
from .errors import AdaptrackError, InvalidInertia, InvalidParameter, NameNotFound, SimulationDiverged
from .gains import Gains, StiffnessWarning, check_step
from .parameters import ParameterSpace, Parameterization
from .regressor import Dynamics
from .results import Result, atomic_write_bytes, atomic_write_text
from .robots import Payload, Robot, load_robot
from .scenario import CompositeSpec, GammaGroups, PhysicalLawSpec, RelativeGain, ScenarioFile
from .simulation import ScheduledPayload, Simulation
from .trajectories import Fourier, Quintic, Setpoint, SineSum, Trajectory, optimize_fourier

__all__ = ["PreparedRun", "RunOutcome", "csv_name", "lesson_csv", "phase_table", "prepare", "summary", "write_outputs"]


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
    """

    file: ScenarioFile
    robot: Robot
    payloads: tuple[ScheduledPayload, ...]
    trajectory: Trajectory
    controllers: list[Controller]
    simulations: list[Simulation]
    out_dir: Path
    warnings: list[str] = field(default_factory=list)

    def execute(self, progress: Callable[[str, int, int], None] | None = None) -> RunOutcome:
        """Run every simulation; a diverged run is kept (partial) and the others still run."""
        results: dict[str, Result] = {}
        diverged: dict[str, SimulationDiverged] = {}
        started = _time.perf_counter()
        for sim in self.simulations:
            name = sim.controller.name
            callback = (lambda done, total, _n=name: progress(_n, done, total)) if progress else None
            try:
                results[name] = sim.run(callback)
            except SimulationDiverged as exc:
                results[name] = exc.result
                diverged[name] = exc
        return RunOutcome(self, results, diverged, _time.perf_counter() - started)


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


# ----------------------------------------------------------------------------------------------
# prepare: the second validation pass
# ----------------------------------------------------------------------------------------------


def prepare(file: ScenarioFile, out_dir: str | Path | None = None) -> PreparedRun:
    """Resolve a scenario against its robot and check everything that needs the robot.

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

    payloads = tuple(_payload(file, robot, i) for i in range(len(sc.payloads)))
    trajectory = _trajectory(file, nv, robot)
    q0 = _vector(file, "robot.initial_q", spec.initial_q, nv)
    dq0 = _vector(file, "robot.initial_dq", spec.initial_dq, nv)
    if q0 is None:
        q0 = trajectory.evaluate(0.0)[0]
    dynamics = Dynamics(robot.model)
    gains = _gains(file, nv, dynamics.mass_matrix(q0))
    messages: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", StiffnessWarning)
        try:
            check_step(sc.simulation.dt, dynamics.mass_matrix(q0), gains)
        except InvalidParameter as exc:
            raise err("controller.gains.K_D", f"{exc} (simulation.dt = {sc.simulation.dt})") from None
    messages += [f"{file.path}: controller.gains: {w.message}" for w in caught]

    main = _controller(file, robot, payloads, gains, sc.controller.type)
    controllers: list[Controller] = [main]
    for i, kind in enumerate(sc.compare):
        if kind == sc.controller.type and kind != "slotine_li":
            raise err(f"compare.{i}", f"'{kind}' is already the controller under test")
        if kind in [c.name for c in controllers]:
            raise err(f"compare.{i}", f"'{kind}' listed twice")
        controllers.append(_controller(file, robot, payloads, gains, kind))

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
                    **_realism(file, robot),
                )
            )
        except AdaptrackError as exc:
            raise err(_realism_field(str(exc)), str(exc)) from None
    messages += _sampling_warnings(file, dynamics.mass_matrix(q0), gains)
    if sc.outputs.lesson_csv and (nv != 1 or main.n_states == 0):
        raise err("outputs.lesson_csv", "the lesson layout needs a 1-DOF robot and an adaptive controller")
    return PreparedRun(file, robot, payloads, trajectory, controllers, simulations, _out_dir(file, out_dir), messages)


def _realism(file: ScenarioFile, robot: Robot) -> dict:
    """Simulation keywords of the ``plant``, ``simulation`` (mode) and ``outputs.diagnostics`` sections."""
    sc = file.scenario
    plant, sim = sc.plant, sc.simulation
    nv = robot.nv
    for key in ("coulomb", "armature"):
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
    return {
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


def _payload(file: ScenarioFile, robot: Robot, index: int) -> ScheduledPayload:
    spec = file.scenario.payloads[index]
    where = f"payloads.{index}"
    if not robot.model.existFrame(spec.frame):
        raise file.error(f"{where}.frame", str(NameNotFound("frame", spec.frame, robot.frame_names)))
    try:
        if spec.shape is not None:
            shape = spec.shape
            if shape.box is not None:
                payload = Payload.box(spec.frame, spec.mass, shape.box, spec.com, spec.name)
            elif shape.sphere is not None:
                payload = Payload.sphere(spec.frame, spec.mass, shape.sphere, spec.com, spec.name)
            else:
                payload = Payload.cylinder(spec.frame, spec.mass, *shape.cylinder, spec.com, spec.name)
        else:
            try:
                inertia = np.asarray(spec.inertia, dtype=float)
                got = f"shape {inertia.shape}"
            except ValueError:
                inertia, got = None, "rows of different lengths"
            if inertia is None or inertia.shape not in ((3,), (3, 3)):
                raise file.error(f"{where}.inertia", f"expected 3 principal moments or a 3x3 matrix, got {got}")
            payload = Payload(spec.frame, spec.mass, tuple(spec.com), inertia, None, spec.name)
    except InvalidInertia as exc:
        raise file.error(f"{where}.inertia" if spec.inertia is not None else f"{where}.shape", str(exc)) from None
    t_off = math.inf if spec.detach is None else spec.detach
    if spec.attach >= file.scenario.simulation.duration:
        raise file.error(f"{where}.attach", f"{spec.attach} s is not before the end of the run ({file.scenario.simulation.duration} s)")
    try:
        return ScheduledPayload(payload, spec.attach, t_off)
    except AdaptrackError as exc:
        raise file.error(where, str(exc)) from None


def _trajectory(file: ScenarioFile, nv: int, robot: Robot | None = None) -> Trajectory:
    spec = file.scenario.trajectory
    try:
        if spec.type == "fourier":
            return _fourier(file, robot)
        if spec.type == "sines":
            if len(spec.sines) != nv:
                raise file.error("trajectory.sines", f"expected one list of terms per joint ({nv}), got {len(spec.sines)}")
            offsets = spec.offsets if spec.offsets is not None else [0.0] * nv
            if len(offsets) != nv:
                raise file.error("trajectory.offsets", f"expected {nv} values, got {len(offsets)}")
            return SineSum(
                tuple(offsets),
                tuple(tuple(t.amplitude for t in row) for row in spec.sines),
                tuple(tuple(t.omega for t in row) for row in spec.sines),
                tuple(tuple(t.phase for t in row) for row in spec.sines),
            )
        if spec.type == "quintic":
            times = list(spec.times)
            for i in range(1, len(times)):
                if not times[i] > times[i - 1]:
                    raise file.error(
                        f"trajectory.times.{i}",
                        f"waypoint times must be strictly increasing, got {times[i]:g} after {times[i - 1]:g} "
                        f"(times: {times})",
                    )
            rows = spec.waypoints
            for i, row in enumerate(rows):
                if len(row) != nv:
                    raise file.error(f"trajectory.waypoints.{i}", f"expected {nv} values, got {len(row)}")
            if len(rows) != len(spec.times):
                raise file.error("trajectory.waypoints", f"expected {len(spec.times)} rows (one per time), got {len(rows)}")
            return Quintic(tuple(spec.times), tuple(tuple(r) for r in rows))
        if len(spec.position) != nv:
            raise file.error("trajectory.position", f"expected {nv} values, got {len(spec.position)}")
        return Setpoint(tuple(spec.position))
    except InvalidParameter as exc:
        raise file.error(f"trajectory.{'times' if spec.type == 'quintic' else spec.type}", str(exc)) from None


def _fourier(file: ScenarioFile, robot: Robot | None) -> Fourier:
    """``trajectory.type: fourier``: explicit coefficients (limits checked) or optimised ones."""
    spec = file.scenario.trajectory
    nv = robot.nv
    model = robot.model
    if spec.optimize is not None:
        opt = spec.optimize
        pspec = file.scenario.controller.parameterization
        space = ParameterSpace.for_robot(
            robot, coulomb=pspec.coulomb, armature=pspec.armature, coulomb_epsilon=pspec.coulomb_smoothing
        )
        trajectory, info = optimize_fourier(
            robot, harmonics=opt.harmonics, base_frequency=spec.base_frequency,
            seed=file.scenario.seed if opt.seed is None else opt.seed, iterations=opt.iterations,
            time_budget=opt.time_budget, margin=opt.margin, max_velocity=opt.max_velocity, space=space,
        )
        if spec.offsets is not None:
            raise file.error("trajectory.offsets", "offsets are optimised with 'optimize'; give explicit a, b to fix them")
        object.__setattr__(trajectory, "optimization", info)
        return trajectory
    for key in ("offsets", "a", "b"):
        value = getattr(spec, key)
        rows = len(value)
        if rows != nv:
            raise file.error(f"trajectory.{key}", f"expected {nv} {'values' if key == 'offsets' else 'rows'} (one per joint), got {rows}")
    try:
        trajectory = Fourier(spec.base_frequency, tuple(spec.offsets), tuple(map(tuple, spec.a)), tuple(map(tuple, spec.b)))
        lower, upper, _ = (np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit), None)
        velocity = np.asarray(model.velocityLimit, float)
        finite = np.isfinite(lower) & np.isfinite(upper) & (np.abs(lower) < 1e6) & (np.abs(upper) < 1e6)
        velocity = np.where(np.isfinite(velocity) & (velocity > 0) & (velocity < 1e6), velocity, np.inf)
        trajectory.check_limits(np.where(finite, lower, -np.inf), np.where(finite, upper, np.inf), velocity, robot.joint_names)
    except InvalidParameter as exc:
        raise file.error("trajectory", str(exc)) from None
    return trajectory


def _gains(file: ScenarioFile, nv: int, mass_matrix: np.ndarray) -> Gains:
    spec = file.scenario.controller.gains
    from .gains import as_spd

    try:
        lam = as_spd("Lambda", _array("Lambda", spec.Lambda), nv)
    except InvalidParameter as exc:
        raise file.error("controller.gains.Lambda", _unprefixed(exc, "Lambda")) from None
    try:
        if isinstance(spec.K_D, RelativeGain):
            return Gains.from_bandwidth(mass_matrix, lam, spec.K_D.bandwidth, diagonal=spec.K_D.diagonal)
        return Gains(lam, as_spd("K_D", _array("K_D", spec.K_D), nv))
    except InvalidParameter as exc:
        raise file.error("controller.gains.K_D", _unprefixed(exc, "K_D")) from None


def _unprefixed(exc: Exception, name: str) -> str:
    """The message without the ``<name>: `` prefix that the field path already says."""
    text = str(exc)
    return text[len(name) + 2 :] if text.startswith(f"{name}: ") else text


def _array(name: str, value) -> np.ndarray:
    """``value`` as a float array; a matrix with rows of different lengths is an InvalidParameter."""
    try:
        return np.asarray(value, dtype=float)
    except ValueError:
        raise InvalidParameter(f"{name}: a matrix needs rows of equal length, got {value}") from None


def _controller(file: ScenarioFile, robot: Robot, payloads, gains: Gains, kind: str) -> Controller:
    if kind == "computed_torque":
        return ComputedTorque(robot.model, gains)
    if kind == "pd_gravity":
        return PDGravity(robot.model, gains)
    spec = file.scenario.controller
    pspec = spec.parameterization
    space = ParameterSpace.for_robot(
        robot, coulomb=pspec.coulomb, armature=pspec.armature, coulomb_epsilon=pspec.coulomb_smoothing
    )
    nominal = space.theta_of(robot.model)
    param = _parameterization(file, robot, space, nominal, payloads)
    law = _law(file, robot, param)
    phi0 = param.from_full(nominal) * spec.initial_estimates.scale
    for name, value in spec.initial_estimates.values.items():
        if name not in param.names:
            raise file.error(
                f"controller.initial_estimates.values.{name}",
                str(NameNotFound("adapted parameter", name, param.names)),
            )
        phi0[param.names.index(name)] = value
    if not np.all(np.isfinite(phi0)):
        bad = param.names[int(np.flatnonzero(~np.isfinite(phi0))[0])]
        raise file.error("controller.initial_estimates", f"initial estimate of '{bad}' is not finite")
    robust = _robust(file, param, law)
    limits = np.asarray(robot.model.effortLimit, dtype=float).copy()
    if spec.saturation_aware and not np.all((limits > 0) & np.isfinite(limits)):
        raise file.error("controller.saturation_aware", f"needs positive URDF effort limits on every joint, got {limits.tolist()}")
    try:
        return SlotineLi(robot.model, param, law, gains, phi0, torque_limits=limits if spec.saturation_aware else None,
                         saturation_aware=spec.saturation_aware, robust=robust)
    except AdaptrackError as exc:
        where = {"physically_consistent": "controller.adaptation.law"}.get(law.name, "controller")
        if robust is not None and "projection" in str(exc):
            where = "controller.adaptation.robust.projection"
        raise file.error(where, str(exc)) from None


def _law(file: ScenarioFile, robot: Robot, param: Parameterization):
    """The update law of ``controller.adaptation`` (gradient, composite, physically consistent)."""
    spec = file.scenario.controller.adaptation
    where = "controller.adaptation"
    if spec.law == "gradient":
        return Gradient(_gamma(file, param), param.size)
    if spec.law == "composite":
        options = spec.composite or CompositeSpec()
        gamma = _gamma(file, param)
        weight = options.weight
        if isinstance(weight, list) and len(weight) != robot.nv:
            raise file.error(f"{where}.composite.weight", f"expected one value per joint ({robot.nv}), got {len(weight)}")
        try:
            return Composite(robot.model, param, gamma, filter_bandwidth=options.filter_bandwidth, weight=weight,
                             forgetting=options.forgetting, gain_bound=options.gain_bound)
        except InvalidParameter as exc:
            field_name = f"{where}.composite.gain_bound" if "gain_bound" in str(exc) else f"{where}.composite"
            raise file.error(field_name, str(exc)) from None
    options = spec.physically_consistent or PhysicalLawSpec()
    gamma = spec.gamma
    if not isinstance(gamma, (int, float)) and not (isinstance(gamma, dict) and not isinstance(gamma, GammaGroups)):
        raise file.error(
            f"{where}.gamma",
            "law 'physically_consistent' takes one gamma (scalar) for every body, or a mapping body -> gamma "
            "(the log-det metric scales each body's ten parameters itself); the viscous gain is "
            "physically_consistent.viscous_gamma",
        )
    try:
        return PhysicallyConsistent(param, gamma, viscous_gamma=options.viscous_gamma, viscous_rule=options.viscous_rule)
    except InvalidParameter as exc:
        field_name = f"{where}.gamma" if str(exc).startswith("gamma") else "controller.parameterization"
        raise file.error(field_name, f"law 'physically_consistent': {exc}") from None


def _robust(file: ScenarioFile, param: Parameterization, law) -> Robust | None:
    """``controller.adaptation.robust`` resolved against the adapted parameters."""
    spec = file.scenario.controller.adaptation.robust
    if spec is None:
        return None
    where = "controller.adaptation.robust"
    lower = upper = floor = layer = body_index = None
    if spec.projection is not None:
        proj = spec.projection
        if proj.bounds:
            lower, upper = np.full(param.size, -np.inf), np.full(param.size, np.inf)
            for name, (lo, hi) in proj.bounds.items():
                if name not in param.names:
                    raise file.error(f"{where}.projection.bounds.{name}", str(NameNotFound("adapted parameter", name, param.names)))
                lower[param.names.index(name)], upper[param.names.index(name)] = lo, hi
        if proj.physical_floor is not None:
            try:
                body_index = body_groups(param)[1]
            except InvalidParameter as exc:
                raise file.error(f"{where}.projection.physical_floor", str(exc)) from None
            floor, layer = proj.physical_floor, proj.physical_layer
    try:
        return Robust(sigma=spec.sigma, deadzone=spec.deadzone, lower=lower, upper=upper,
                      physical_floor=floor, physical_layer=layer, body_index=body_index)
    except InvalidParameter as exc:
        raise file.error(where, str(exc)) from None


def _parameterization(file, robot, space, nominal, payloads) -> Parameterization:
    spec = file.scenario.controller.parameterization
    where = "controller.parameterization"
    try:
        if spec.kind == "base":
            from .identification import base_parameters

            base = base_parameters(robot, space, friction=spec.friction, seed=file.scenario.seed)
            return Parameterization.base(space, base, None if spec.friction else nominal)
        if spec.kind == "full":
            return Parameterization.full(space, friction=spec.friction, known_theta=nominal)
        if spec.kind == "subset":
            for i, name in enumerate(spec.parameters):
                if name not in space.names:
                    raise file.error(f"{where}.parameters.{i}", str(NameNotFound("parameter", name, space.names)))
            return Parameterization.subset(space, spec.parameters, nominal)
        if spec.kind == "lumped":
            for lumped, terms in spec.combinations.items():
                for name in terms:
                    if name not in space.names:
                        raise file.error(
                            f"{where}.combinations.{lumped}.{name}",
                            str(NameNotFound("parameter", name, space.names)),
                        )
            return Parameterization.lumped(space, spec.combinations, nominal)
        body = spec.body
        if body is None:
            if not payloads:
                raise file.error(f"{where}.kind", "'payload_only' needs a payload (or 'body')")
            body = robot.body_names[robot.payload_joint(payloads[0].payload) - 1]
        if body not in space.body_names:
            raise file.error(f"{where}.body", str(NameNotFound("body", body, space.body_names)))
        return Parameterization.payload_only(space, body, nominal)
    except InvalidParameter as exc:
        raise file.error(where, str(exc)) from None


def _group(name: str) -> str:
    suffix = name.rsplit(".", 1)[-1]
    if suffix.endswith("R") and suffix[:-1] in ("m", "viscous") + tuple(f"mc_{a}" for a in "xyz") + tuple(
        f"I_{a}" for a in ("xx", "xy", "yy", "xz", "yz", "zz")
    ):
        suffix = suffix[:-1]  # a regrouped base parameter (identification.py) keeps its leading group
    if suffix == "m":
        return "mass"
    if suffix.startswith("mc_"):
        return "first_moment"
    if suffix.startswith("I_"):
        return "inertia"
    if suffix == "viscous":
        return "viscous"
    return "default"


def _format_names(names, limit: int = 40) -> str:
    names = list(names)
    shown = ", ".join(names[:limit])
    return shown + (f", ... ({len(names) - limit} more)" if len(names) > limit else "")


def _gamma(file: ScenarioFile, param: Parameterization):
    gamma = file.scenario.controller.adaptation.gamma
    where = "controller.adaptation.gamma"
    if isinstance(gamma, GammaGroups):
        values = []
        for name in param.names:
            group = _group(name)
            value = getattr(gamma, group, None) if group != "default" else None
            if value is None:
                value = gamma.default
            if value is None:
                raise file.error(where, f"no gain for '{name}' (group '{group}'); add '{group}' or 'default'")
            values.append(value)
        return np.array(values)
    if isinstance(gamma, dict):
        default = gamma.get("default")
        groups = [g for g in GammaGroups.model_fields if g != "default"]
        unknown = [k for k in gamma if k != "default" and k not in param.names]
        if unknown:
            # A dict that is not all group names: a misspelt group, or groups mixed with names.
            non_group = [k for k in unknown if k not in groups]
            if non_group:
                key = non_group[0]
                close = difflib.get_close_matches(key, [*groups, "default", *param.names], n=1)
                hint = f"; did you mean '{close[0]}'?" if close else ""
                raise file.error(
                    f"{where}.{key}",
                    f"'{key}' is neither a group ({', '.join(groups)}, default) nor an adapted "
                    f"parameter{hint} (adapted parameters: {_format_names(param.names)})",
                )
            key = unknown[0]
            raise file.error(
                f"{where}.{key}",
                f"'{key}' is a group, but the other keys are parameter names; give gamma either by "
                f"group ({', '.join(groups)}, default) or by adapted parameter name, not both",
            )
        values = []
        for name in param.names:
            value = gamma.get(name, default)
            if value is None:
                raise file.error(where, f"no gain for '{name}'; give it or a 'default'")
            values.append(value)
        return np.array(values)
    try:
        from .gains import as_spd

        array = _array("Gamma", gamma)
        as_spd("Gamma", array, param.size)
    except InvalidParameter as exc:
        raise file.error(where, f"{_unprefixed(exc, 'Gamma')} (adapted parameters: {param.size})") from None
    return array


# ----------------------------------------------------------------------------------------------
# outputs
# ----------------------------------------------------------------------------------------------


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for dist in ("adaptrack", "pin", "numpy", "example-robot-data", "meshcat", "pydantic", "ruamel.yaml"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    return versions


def csv_name(outcome: RunOutcome, controller: str) -> str:
    """``trajectory.csv`` for the controller under test, ``trajectory_<name>.csv`` for baselines."""
    return "trajectory.csv" if controller == outcome.prepared.controllers[0].name else f"trajectory_{controller}.csv"


def phase_table(outcome: RunOutcome, result: Result) -> list[dict]:
    """RMSE per payload phase, and over each phase's last 2 s (how well it recovered)."""
    times = [0.0, *result.event_times, float(result.time[-1]) + 1e-9] if result.time.size else [0.0]
    rows = []
    for t0, t1 in zip(times[:-1], times[1:]):
        settled = max(t0, t1 - 2.0)
        rows.append(
            {"t_start": t0, "t_end": min(t1, float(result.time[-1])), "rmse": result.rmse_between(t0, t1),
             "rmse_last2": result.rmse_between(settled, t1)}
        )
    return rows


def summary(outcome: RunOutcome) -> dict:
    """The ``summary.json`` content."""
    prep = outcome.prepared
    sc = prep.file.scenario
    robot = prep.robot
    main = outcome.main
    controllers = {}
    for name, result in outcome.results.items():
        metrics = result.metrics()
        entry = {
            **_clean(metrics.as_dict(result.joint_names)),
            "completed": result.completed,
            "wall_time": result.wall_time,
            "csv": csv_name(outcome, name),
            "phases": _clean(phase_table(outcome, result)),
        }
        if name in outcome.diverged:
            exc = outcome.diverged[name]
            entry["diverged"] = {"time": exc.time, "quantity": exc.quantity, "name": exc.index_name, "message": str(exc)}
        controllers[name] = entry
    parameters = {}
    # The truth once per payload phase (one entry per phase, in time order, repeats kept).
    first_of_phase = np.unique(main.phase, return_index=True)[1] if main.phase.size else []
    if main.theta_hat is not None and main.theta_hat.shape[0]:
        for i, name in enumerate(main.parameter_names):
            parameters[name] = {
                "true": float(main.theta_true[-1, i]),
                "initial": float(main.theta_hat[0, i]),
                "final": float(main.theta_hat[-1, i]),
            }
            if len(main.event_times):
                parameters[name]["true_by_phase"] = [float(main.theta_true[k, i]) for k in first_of_phase]
    payloads = []
    for item in prep.payloads:
        p = item.payload
        payloads.append(
            {"name": p.name, "frame": p.frame, "mass": p.mass, "com": list(p.com),
             "inertia": [list(r) for r in p.inertia], "shape": None if p.shape is None else {p.shape[0]: list(p.shape[1])},
             "t_on": item.t_on, "t_off": None if math.isinf(item.t_off) else item.t_off}
        )
    return {
        "scenario": str(prep.file.path),
        "name": prep.file.name,
        "scenario_sha256": prep.file.sha256,
        "seed": sc.seed,
        "complete": outcome.complete,
        "versions": _versions(),
        "robot": {
            "name": robot.name, "source": robot.source, "urdf": str(robot.urdf_path),
            "locked_joints": list(robot.locked_joints), "dof": robot.nv, "joints": list(robot.joint_names),
        },
        "payloads": payloads,
        "simulation": {"dt": sc.simulation.dt, "duration": sc.simulation.duration, "integrator": sc.simulation.integrator,
                       **({"mode": "sampled", "control_rate": sc.simulation.control_rate,
                           "adaptation_integrator": sc.simulation.adaptation_integrator}
                          if sc.simulation.mode == "sampled" else {})},
        "plant": sc.plant.model_dump(mode="json"),
        "controller_under_test": prep.controllers[0].name,
        "controllers": controllers,
        "parameters": parameters,
        **_identification_summary(prep, main),
        "wall_time": outcome.wall_time,
        "command": " ".join(sys.argv),
    }


def _identification_summary(prep: PreparedRun, main: Result) -> dict:
    """``trajectory_optimization``, ``base_parameters`` (kind base) and ``diagnostics`` entries."""
    out: dict = {}
    info = getattr(prep.trajectory, "optimization", None)
    if info is not None:
        traj = prep.trajectory
        out["trajectory_optimization"] = {
            **info, "base_frequency": traj.base_frequency, "offsets": list(traj.offsets),
            "a": [list(r) for r in traj.a], "b": [list(r) for r in traj.b],
        }
    controller = prep.controllers[0]
    param = getattr(controller, "parameterization", None)
    if param is not None and param.kind == "base":
        names = param.space.names
        out["base_parameters"] = {
            "rank": param.size,
            "base": [{"name": n, "terms": {names[i]: float(param.reading[k, i]) for i in np.flatnonzero(param.reading[k])}}
                     for k, n in enumerate(param.names)],
            "unidentifiable": _unidentifiable(param),
        }
    if main.diagnostics is not None:
        out["diagnostics"] = _clean(main.diagnostics.summary())
        out["diagnostics"]["csv"] = "diagnostics.csv"
    return out


def _unidentifiable(param: Parameterization) -> list[str]:
    """Analysed parameters that no base parameter reads (zero column of K)."""
    space = param.space
    read = np.any(param.reading != 0.0, axis=0)
    analysed = np.ones(space.size, dtype=bool)
    if not read[space.n_inertial :].any():  # friction blocks were held, not analysed
        analysed[space.n_inertial :] = False
    return [space.names[i] for i in np.flatnonzero(analysed & ~read)]


def _clean(value):
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def lesson_csv(result: Result) -> str:
    """The lesson's own layout: ``time,q,q_d,error,s,torque,J_hat,b_hat,h_hat``."""
    import io

    names = [n.split(".")[-1] for n in result.parameter_names]
    header = ",".join(["time", "q", "q_d", "error", "s", "torque", *[f"{n}_hat" for n in names]])
    data = np.column_stack([result.time, result.q[:, 0], result.q_d[:, 0], result.e[:, 0], result.s[:, 0], result.tau[:, 0], result.theta_hat])
    buffer = io.StringIO()
    np.savetxt(buffer, data, delimiter=",", header=header, comments="")
    return buffer.getvalue()


def write_outputs(outcome: RunOutcome, *, plots: bool = True) -> list[Path]:
    """Write CSVs, summary.json and plots into the run's folder, each atomically.

    Returns:
        The written paths.
    """
    prep = outcome.prepared
    out = prep.out_dir
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, result in outcome.results.items():
        path = out / csv_name(outcome, name)
        result.to_csv(path)
        written.append(path)
    if outcome.main.diagnostics is not None:
        path = out / "diagnostics.csv"
        outcome.main.diagnostics.to_csv(path)
        written.append(path)
    if prep.file.scenario.outputs.lesson_csv:
        path = out / "lesson_results.csv"
        atomic_write_text(path, lesson_csv(outcome.main))
        written.append(path)
    if plots and prep.file.scenario.outputs.plots:
        from .plots import render_plots

        for filename, png in render_plots(outcome, prep.file.scenario.outputs.plots).items():
            atomic_write_bytes(out / filename, png)
            written.append(out / filename)
    path = out / "summary.json"
    atomic_write_text(path, json.dumps(summary(outcome), indent=2) + "\n")
    written.append(path)
    return written


