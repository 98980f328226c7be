"""Scenario sections resolved against the robot: payloads, trajectory, gains, controllers, laws.

The building blocks of :func:`adaptrack.scenario.runner.prepare` (the second validation pass): each
turns one section of a :class:`~adaptrack.scenario.files.ScenarioFile` into the object it describes
and raises a :class:`~adaptrack.errors.ScenarioError` naming the file, the field and the
allowed values when the section does not fit the robot.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from adaptrack.control import Controller, PDGains
from adaptrack.control.gains import Gains
from adaptrack.control.laws import Robust, body_groups
from adaptrack.control.laws.registry import LawOptionError, LawRequest, law_entry
from adaptrack.control.registry import AdaptiveParts, ControllerRequest, controller_entry
from adaptrack.control.trajectories import Fourier, Quintic, Setpoint, SineSum, Trajectory, optimize_fourier
from adaptrack.errors import AdaptrackError, InvalidInertia, InvalidParameter, NameNotFound
from adaptrack.model.model_choice import ModelChoice, ModelKind, identified_model
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.robots import Payload, Robot
from adaptrack.scenario.controller_schema import GammaGroups, ModelSpec, RelativeGain
from adaptrack.scenario.files import ScenarioFile
from adaptrack.sim.simulation import ScheduledPayload

__all__ = ["pd_gains_of", "resolve_controller", "resolve_gains", "resolve_payload", "resolve_trajectory"]


def resolve_payload(file: ScenarioFile, robot: Robot, index: int) -> ScheduledPayload:
    """``payloads.<index>`` as a scheduled payload on ``robot``."""
    spec = file.scenario.payloads[index]
    where = f"payloads.{index}"
    if not robot.model.existFrame(spec.frame):
        raise file.error(f"{where}.frame", str(NameNotFound("frame", spec.frame, robot.frame_names)))
    if robot.model.frames[robot.model.getFrameId(spec.frame)].parentJoint == 0:
        moving = [f.name for f in robot.model.frames if f.parentJoint != 0]
        raise file.error(
            f"{where}.frame",
            f"frame '{spec.frame}' is fixed to the world (on no moving joint): a payload there has no effect; "
            f"frames on moving links: {_format_names(moving)}",
        )
    try:
        if spec.shape is not None:
            shape = spec.shape
            if shape.box is not None:
                payload = Payload.box(spec.frame, spec.mass, shape.box, spec.com, spec.name)
            elif shape.sphere is not None:
                payload = Payload.sphere(spec.frame, spec.mass, shape.sphere, spec.com, spec.name)
            else:
                assert shape.cylinder is not None  # exactly one primitive (ShapeSpec)
                payload = Payload.cylinder(
                    spec.frame, spec.mass, shape.cylinder[0], shape.cylinder[1], spec.com, spec.name
                )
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
        raise file.error(
            f"{where}.attach",
            f"{spec.attach} s is not before the end of the run ({file.scenario.simulation.duration} s)",
        )
    try:
        return ScheduledPayload(payload, spec.attach, t_off)
    except AdaptrackError as exc:
        raise file.error(where, str(exc)) from None


def resolve_trajectory(file: ScenarioFile, nv: int, robot: Robot | None = None, *, optimize: bool = True) -> Trajectory:
    """``trajectory``: sines, quintic waypoints, Fourier (explicit or optimised) or a setpoint.

    ``optimize=False`` (``adaptrack check``): a Fourier ``optimize`` trajectory is not optimised;
    its feasible starting guess (one objective evaluation: the base parameters and the limits
    checked) stands in, and its ``optimization`` info says ``"deferred"``.
    """
    spec = file.scenario.trajectory
    try:
        if spec.type == "fourier":
            return _fourier(file, robot, optimize)
        if spec.type == "sines":
            assert spec.sines is not None  # the schema requires it for this type
            if len(spec.sines) != nv:
                raise file.error(
                    "trajectory.sines", f"expected one list of terms per joint ({nv}), got {len(spec.sines)}"
                )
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
            assert spec.times is not None and spec.waypoints is not None  # the schema requires it for this type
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
                raise file.error(
                    "trajectory.waypoints", f"expected {len(spec.times)} rows (one per time), got {len(rows)}"
                )
            return Quintic(tuple(spec.times), tuple(tuple(r) for r in rows))
        assert spec.position is not None  # the schema requires it for this type (setpoint)
        if len(spec.position) != nv:
            raise file.error("trajectory.position", f"expected {nv} values, got {len(spec.position)}")
        return Setpoint(tuple(spec.position))
    except InvalidParameter as exc:
        raise file.error(f"trajectory.{'times' if spec.type == 'quintic' else spec.type}", str(exc)) from None


def _fourier(file: ScenarioFile, robot: Robot | None, optimize: bool = True) -> Fourier:
    """``trajectory.type: fourier``: explicit coefficients (limits checked) or optimised ones.

    Or, deferred, the start.
    """
    spec = file.scenario.trajectory
    assert robot is not None  # a Fourier trajectory is checked against the robot's limits
    assert spec.base_frequency is not None  # the schema requires it for this type
    nv = robot.nv
    model = robot.model
    if spec.optimize is not None:
        opt = spec.optimize
        pspec = file.scenario.controller.parameterization
        space = ParameterSpace.for_robot(
            robot, coulomb=pspec.coulomb, armature=pspec.armature, coulomb_epsilon=pspec.coulomb_smoothing
        )
        trajectory, info = optimize_fourier(
            robot,
            harmonics=opt.harmonics,
            base_frequency=spec.base_frequency,
            seed=file.scenario.seed if opt.seed is None else opt.seed,
            iterations=opt.iterations if optimize else 1,
            time_budget=opt.time_budget,
            margin=opt.margin,
            max_velocity=opt.max_velocity,
            space=space,
        )
        if not optimize:
            info = {**info, "deferred": True}
        if spec.offsets is not None:
            raise file.error(
                "trajectory.offsets", "offsets are optimised with 'optimize'; give explicit a, b to fix them"
            )
        object.__setattr__(trajectory, "optimization", info)
        return trajectory
    for key in ("offsets", "a", "b"):
        value = getattr(spec, key)
        rows = len(value)
        if rows != nv:
            raise file.error(
                f"trajectory.{key}",
                f"expected {nv} {'values' if key == 'offsets' else 'rows'} (one per joint), got {rows}",
            )
    assert spec.offsets is not None and spec.a is not None and spec.b is not None  # explicit: required
    try:
        trajectory = Fourier(
            spec.base_frequency, tuple(spec.offsets), tuple(map(tuple, spec.a)), tuple(map(tuple, spec.b))
        )
        lower, upper, _ = (np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit), None)
        velocity = np.asarray(model.velocityLimit, float)
        finite = np.isfinite(lower) & np.isfinite(upper) & (np.abs(lower) < 1e6) & (np.abs(upper) < 1e6)
        velocity = np.where(np.isfinite(velocity) & (velocity > 0) & (velocity < 1e6), velocity, np.inf)
        trajectory.check_limits(
            np.where(finite, lower, -np.inf), np.where(finite, upper, np.inf), velocity, robot.joint_names
        )
    except InvalidParameter as exc:
        raise file.error("trajectory", str(exc)) from None
    return trajectory


def resolve_gains(file: ScenarioFile, nv: int, mass_matrix: np.ndarray) -> Gains:
    """``controller.gains``: Lambda and K_D (explicit, or from a bandwidth on ``mass_matrix``)."""
    spec = file.scenario.controller.gains
    from adaptrack.control.gains import as_spd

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


def _model_choice(file: ScenarioFile, spec) -> ModelChoice:
    if spec == "nominal":
        return ModelChoice()
    if spec == "true":
        return ModelChoice(ModelKind.TRUE)
    assert isinstance(spec, ModelSpec)
    if spec.scaled is not None:
        return ModelChoice(ModelKind.SCALED, factor=spec.scaled)
    if spec.perturbed is not None:
        return ModelChoice(ModelKind.PERTURBED, relative=spec.perturbed.relative, seed=spec.perturbed.seed)
    kind = ModelKind.IDENTIFIED if spec.identified is not None else ModelKind.URDF
    source = spec.identified if spec.identified is not None else spec.urdf
    assert source is not None  # ModelSpec holds exactly one of scaled, perturbed, urdf, identified
    path = Path(source).expanduser()
    return ModelChoice(kind, urdf=(path if path.is_absolute() else file.base_dir / path).resolve())


def _controller_models(file: ScenarioFile, robot: Robot, spec, where: str, plant_models) -> tuple[ModelChoice, tuple]:
    choice = _model_choice(file, spec)
    try:
        return choice, choice.build(robot, plant_models)
    except NameNotFound as exc:
        raise file.error(f"{where}.urdf", str(exc)) from None
    except AdaptrackError as exc:
        field = {ModelKind.URDF: f"{where}.urdf", ModelKind.IDENTIFIED: f"{where}.identified"}.get(choice.kind, where)
        raise file.error(field, str(exc)) from None


def pd_gains_of(file: ScenarioFile, where: str, K_p, K_v, nv: int) -> PDGains:
    """``K_p``, ``K_v`` of ``where`` as SPD matrices (scalar, diagonal or matrix each)."""
    from adaptrack.control.gains import as_spd

    matrices = []
    for key, value in (("K_p", K_p), ("K_v", K_v)):
        try:
            matrices.append(as_spd(key, _array(key, value), nv))
        except InvalidParameter as exc:
            raise file.error(f"{where}.{key}", _unprefixed(exc, key)) from None
    return PDGains(matrices[0], matrices[1], source="given")


def resolve_controller(
    file: ScenarioFile,
    robot: Robot,
    payloads,
    gains: Gains,
    kind: str,
    model_spec="nominal",
    model_where: str = "controller.model",
    plant_models=(),
    q0=None,
    pd_gains: PDGains | None = None,
    name: str | None = None,
) -> Controller:
    """The controller ``kind`` (the one under test or a baseline) on its model, with its law and estimates.

    Args:
        model_spec: The ``model`` entry (``"nominal"``, ``"true"`` or a :class:`ModelSpec`).
        model_where: Its field path, for messages.
        plant_models: The plant's model per payload phase (for ``model: true``).
        q0: Initial configuration (default computed-torque gains).
        pd_gains: Given ``K_p``, ``K_v`` (computed torque, PD), else derived.
        name: Label (default: ``kind``).
    """
    choice, models = _controller_models(file, robot, model_spec, model_where, plant_models)
    built = _build_controller(file, robot, payloads, gains, kind, models, q0, pd_gains, name or kind)
    built.model_choice = choice
    return built


def _build_controller(file, robot, payloads, gains, kind, models, q0, pd_gains, label) -> Controller:
    """The registry's entry ``kind`` built on ``models`` (an adaptive one with its adaptation resolved)."""
    entry = controller_entry(kind)
    adaptive = _adaptation(file, robot, payloads, models[0]) if entry.adapts else None
    request = ControllerRequest(tuple(models), gains, pd_gains, q0, label, adaptive)
    if adaptive is None:
        return entry.build(request)
    try:
        return entry.build(request)
    except AdaptrackError as exc:
        where = {"physically_consistent": "controller.adaptation.law"}.get(adaptive.law.name, "controller")
        if adaptive.robust is not None and "projection" in str(exc):
            where = "controller.adaptation.robust.projection"
        raise file.error(where, str(exc)) from None


def _adaptation(file: ScenarioFile, robot: Robot, payloads, believed) -> AdaptiveParts:
    """``controller.parameterization``, ``adaptation``, ``initial_estimates``, ``saturation_aware`` resolved.

    ``believed``: the model the controller believes at t = 0 (its initial estimates and known part).
    """
    spec = file.scenario.controller
    pspec = spec.parameterization
    space = ParameterSpace.for_robot(
        robot, coulomb=pspec.coulomb, armature=pspec.armature, coulomb_epsilon=pspec.coulomb_smoothing
    )
    nominal = space.theta_of(believed)
    param = _parameterization(file, robot, space, nominal, payloads)
    law = _law(file, robot, param)
    start = nominal
    if spec.initial_estimates.from_ is not None:  # the identified model's values (adaptrack identify)
        start = space.theta_of(_estimates_model(file, robot, spec.initial_estimates.from_))
    phi0 = param.from_full(start) * spec.initial_estimates.scale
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
        raise file.error(
            "controller.saturation_aware", f"needs positive URDF effort limits on every joint, got {limits.tolist()}"
        )
    return AdaptiveParts(
        param,
        law,
        phi0,
        robust=robust,
        torque_limits=limits if spec.saturation_aware else None,
        saturation_aware=spec.saturation_aware,
    )


def _estimates_model(file: ScenarioFile, robot: Robot, text: str):
    """The model of ``controller.initial_estimates.from`` (an identification.json)."""
    path = Path(text).expanduser()
    try:
        return identified_model(robot, (path if path.is_absolute() else file.base_dir / path).resolve())
    except AdaptrackError as exc:
        raise file.error("controller.initial_estimates.from", str(exc)) from None


def _law(file: ScenarioFile, robot: Robot, param: Parameterization):
    """The update law of ``controller.adaptation``, built by its entry in :mod:`adaptrack.control.laws.registry`."""
    spec = file.scenario.controller.adaptation
    entry = law_entry(spec.law)
    options = None
    if entry.options is not None:
        options = getattr(spec, entry.name, None) or entry.options()
    request = LawRequest(robot.model, param, spec.gamma, lambda: _gamma(file, param), options)
    try:
        return entry.build(request)
    except LawOptionError as exc:
        where = exc.field_name if exc.absolute else f"controller.adaptation.{exc.field_name}"
        raise file.error(where, str(exc)) from None
    except InvalidParameter as exc:
        raise file.error("controller.adaptation", f"law '{entry.name}': {exc}") from None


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
                    raise file.error(
                        f"{where}.projection.bounds.{name}", str(NameNotFound("adapted parameter", name, param.names))
                    )
                lower[param.names.index(name)], upper[param.names.index(name)] = lo, hi
        if proj.physical_floor is not None:
            try:
                body_index = body_groups(param)[1]
            except InvalidParameter as exc:
                raise file.error(f"{where}.projection.physical_floor", str(exc)) from None
            floor, layer = proj.physical_floor, proj.physical_layer
    try:
        return Robust(
            sigma=spec.sigma,
            deadzone=spec.deadzone,
            lower=lower,
            upper=upper,
            physical_floor=floor,
            physical_layer=layer,
            body_index=body_index,
        )
    except InvalidParameter as exc:
        raise file.error(where, str(exc)) from None


def _parameterization(file, robot, space, nominal, payloads) -> Parameterization:
    spec = file.scenario.controller.parameterization
    where = "controller.parameterization"
    try:
        if spec.kind == "base":
            from adaptrack.model.identifiability import base_parameters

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
            lumped = Parameterization.lumped(space, spec.combinations, nominal)
            if any(len(terms) > 1 for terms in spec.combinations.values()):
                from adaptrack.model.identifiability import cached_base_parameters
                from adaptrack.model.parameters import lumped_unexplained

                unexplained = lumped_unexplained(
                    lumped, cached_base_parameters(robot, space, seed=file.scenario.seed).null_basis
                )
                if unexplained:
                    raise file.error(
                        f"{where}.combinations",
                        "the combinations do not determine the torque: "
                        f"{_format_names(unexplained)} enter the dynamics "
                        "in ways the combinations leave unexplained (add a combination, or change the coefficients)",
                    )
            return lumped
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
                import difflib  # (only for the message)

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
        from adaptrack.control.gains import as_spd

        array = _array("Gamma", gamma)
        as_spd("Gamma", array, param.size)
    except InvalidParameter as exc:
        raise file.error(where, f"{_unprefixed(exc, 'Gamma')} (adapted parameters: {param.size})") from None
    return array
