r"""``adaptrack export``: a scenario's controllers as a self-contained C++ package.

The package (a folder) holds

* ``include/adaptrack_controller.h`` — the C interface (``adaptrack_create`` /
  ``_reset`` / ``_step`` / ``_step_desired`` / ``_estimates`` / ``_destroy``; no exception
  crosses it) and ``include/adaptrack_controller.hpp``, a C++ class over it;
* ``include/adaptrack/controller.hpp`` and ``pinocchio_calls.hpp`` — the per-sample update, the
  very source the simulator's native engine runs (:mod:`adaptrack.engines.native`), and the declarations
  of the Pinocchio algorithms it links from the installed ``libpinocchio_default``;
* ``src/adaptrack_controller.cpp`` — the library: reads the data file, builds the models, runs
  the step without allocating;
* ``controller.dat`` — every number (:mod:`adaptrack.deploy.datafile`): the models (the
  controller's own, after the scenario's model choice; the robot's URDF is copied beside it as
  ``robot.urdf`` for reference), gains, :math:`\Lambda`, :math:`K_D`, :math:`\Gamma`, the
  parameterization, the law and its options, the initial estimates, the desired trajectory (or
  ``external``: the driver gives the desired state), the safety options;
* ``manifest.json`` — names (controllers, joints, estimates) for :func:`adaptrack.deploy.load`;
* ``CMakeLists.txt`` and ``Makefile`` — a shared library against the installed Pinocchio
  (``-lpinocchio_default``: its compiled instantiations, not a rebuild of its templates).

One package carries the controller under test and its baselines (``compare``); ``create``
names the one to run (``NULL``: the controller under test).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from adaptrack.deploy.datafile import DataWriter
from adaptrack.errors import InvalidParameter

__all__ = ["JOINT_TYPES", "export", "export_command", "export_prepared"]

#: Joint types the library builds (Pinocchio's names), coded as in the data file's ``joint_types``.
JOINT_TYPES = {
    "JointModelRX": 0,
    "JointModelRY": 1,
    "JointModelRZ": 2,
    "JointModelPX": 3,
    "JointModelPY": 4,
    "JointModelPZ": 5,
    "JointModelRevoluteUnaligned": 6,
    "JointModelPrismaticUnaligned": 7,
}
PLANS = {"body": 0, "columns": 1, "basis": 2, "known": 3}
LAWS = {"gradient": 0, "physically_consistent": 1}
#: The controller forms the exported C++ implements (``cpp/adaptrack``): what this exporter can write,
#: not which controllers exist (those are adaptrack.control.registry's); any other form is refused.
FORMS = ("slotine_li", "fixed_model", "computed_torque", "pd_gravity", "pd")
TEMPLATES = Path(__file__).with_name("templates")
CPP_INCLUDE = Path(__file__).resolve().parents[1] / "cpp" / "adaptrack"
MARKER = "manifest.json"


class Refused(InvalidParameter):
    """What the library does not run, with the scenario field that asks for it."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def _models_of(controller) -> list:
    """The controller's Pinocchio model per payload phase (one unless it follows the plant)."""
    phases = getattr(controller, "_phase_dynamics", ())
    if len(phases) > 1:
        return [d.model for d in phases]
    return [controller.dynamics.model]


class _Models:
    """The distinct models the controllers use, written once each."""

    def __init__(self):
        self.models: list = []

    def index(self, model) -> int:
        for i, known in enumerate(self.models):
            if known is model:
                return i
        self.models.append(model)
        return len(self.models) - 1


def _write_model(w: DataWriter, name: str, model) -> None:
    if model.nq != model.nv:
        raise InvalidParameter(
            f"export: model '{name}' has nq = {model.nq} != nv = {model.nv} (continuous or "
            "free joints): not supported by the exported library"
        )
    types: list[int] = []
    axes: list[float] = []
    placements: list[float] = []
    inertias: list[float] = []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind = joint.shortname()
        if kind not in JOINT_TYPES:
            raise InvalidParameter(
                f"export: joint '{model.names[i]}' is a {kind}; the exported library builds "
                f"{', '.join(sorted(JOINT_TYPES))}"
            )
        types.append(JOINT_TYPES[kind])
        axes.extend(np.asarray(joint.extract().axis, float) if "Unaligned" in kind else (0.0, 0.0, 0.0))
        placement = model.jointPlacements[i]
        placements.extend([*np.asarray(placement.rotation).reshape(-1), *np.asarray(placement.translation)])
        inertia = model.inertias[i]
        Ic = np.asarray(inertia.inertia)  # about the centre of mass
        inertias.extend(
            [inertia.mass, *np.asarray(inertia.lever), Ic[0, 0], Ic[1, 0], Ic[1, 1], Ic[2, 0], Ic[2, 1], Ic[2, 2]]
        )
    w.begin("model", name)
    w.integers("nv", model.nv)
    w.integers("parents", [model.parents[i] for i in range(1, model.njoints)])
    w.integers("joint_types", types)
    w.numbers("joint_axes", axes)
    w.numbers("placements", placements)
    w.numbers("inertias", inertias)
    w.numbers("gravity", np.asarray(model.gravity.vector, float))
    w.numbers("damping", model.damping)
    w.numbers("friction", model.friction)
    w.numbers("armature", model.armature)
    w.numbers("effort_limit", model.effortLimit)
    w.numbers("velocity_limit", model.velocityLimit)
    w.numbers("lower_position_limit", model.lowerPositionLimit)
    w.numbers("upper_position_limit", model.upperPositionLimit)
    w.end()


def _write_trajectory(w: DataWriter, trajectory) -> str:
    from adaptrack.control.trajectories import Fourier, Setpoint, SineSum

    if isinstance(trajectory, SineSum):
        terms = [
            (j, a, w_, p)
            for j in range(trajectory.nv)
            for a, w_, p in zip(trajectory.amplitudes[j], trajectory.omegas[j], trajectory.phases[j])
        ]
        w.word("trajectory", "sines")
        w.numbers("offsets", trajectory.offsets)
        w.integers("term_joint", [j for j, *_ in terms])
        w.numbers("term_omega", [float(w_) for _, _, w_, _ in terms])
        w.numbers("term_phase", [float(p) for *_, p in terms])
        w.numbers("term_a", [float(a) for _, a, _, _ in terms])
        w.numbers("term_aw", [float(a) * float(w_) for _, a, w_, _ in terms])
        w.numbers("term_aww", [float(a) * float(w_) * float(w_) for _, a, w_, _ in terms])
        return "sines"
    if isinstance(trajectory, Fourier):
        a, b = np.asarray(trajectory.a, float), np.asarray(trajectory.b, float)
        w.word("trajectory", "fourier")
        w.numbers("offsets", trajectory.offsets)
        w.numbers("fourier_wl", 2.0 * np.pi * trajectory.base_frequency * np.arange(1, a.shape[1] + 1))
        w.numbers("fourier_a", a)  # (nv x L) row-major
        w.numbers("fourier_b", b)
        return "fourier"
    if isinstance(trajectory, Setpoint):
        w.word("trajectory", "setpoint")
        w.numbers("offsets", trajectory.position)
        return "setpoint"
    w.word("trajectory", "external")  # the driver gives q_d, dq_d, ddq_d (adaptrack_step_desired)
    return "external"


def _slotine_li(w: DataWriter, controller, models: _Models) -> dict:
    law = controller.law
    declared = controller.declaration
    if "robust" in declared.modifications:
        raise Refused(
            "controller.adaptation.robust",
            f"export: controller '{controller.name}' has robust "
            "modifications; the exported "
            "library runs the gradient and physically consistent laws (optionally saturation "
            "aware)",
        )
    if declared.law.form not in LAWS:
        raise Refused(
            "controller.adaptation.law",
            f"law '{law.name}' of controller '{controller.name}' is not exported (exported: {', '.join(LAWS)})",
        )
    param = controller.parameterization
    space = param.space
    dyn = controller.dynamics
    p = param.size
    bodies = getattr(controller, "_bodies", None)  # Python's own choice: the payload-only fast path
    if bodies is not None and len(bodies.joints) != 1:
        bodies = None  # (several bodies: the full regressor, equal to rounding)
    if bodies is not None:
        plan, model = "body", bodies.model
    elif param.columns is not None:
        plan, model = "columns", dyn.model
    else:
        plan, model = "basis", dyn.model
    index = models.index(model)
    w.integers("models", [index])
    w.numbers("phase_times", [0.0])
    w.integers("plan", PLANS[plan])
    w.integers("law", LAWS[declared.law.form])
    w.integers("p", p)
    w.integers("f", space.size)
    w.integers("nin", space.n_inertial)
    w.numbers("coulomb_epsilon", space.coulomb_epsilon if space.coulomb else 0.0)
    w.integers("armature_columns", int(space.armature))
    w.numbers("known", param.known)
    if plan == "columns":
        w.numbers("selection", np.asarray(param.columns, float))
    elif plan == "basis":
        w.numbers("selection", np.asarray(param.basis, float).reshape(-1))
    w.integers("joint", bodies.joints[0] if bodies is not None else -1)
    w.numbers("known_viscous", bodies.viscous if bodies is not None else np.zeros(dyn.nv))
    if declared.law.form == "gradient":
        gamma = np.asarray(declared.law.gain, float)
        full = bool(np.count_nonzero(gamma - np.diag(np.diag(gamma))))
        w.integers("gamma_full", int(full))
        w.numbers("gamma", gamma.reshape(-1) if full else -np.diag(gamma))
    else:
        from adaptrack.model import physical

        constants = declared.law.constants
        w.integers("gamma_full", 0)
        w.numbers("gamma", np.zeros(p))
        w.integers("body_index", constants["body_index"])
        w.numbers("body_gamma", constants["gamma"])
        w.integers("viscous_index", constants["viscous_index"])
        w.numbers("viscous_gamma", constants["viscous_gamma"])
        w.integers("viscous_log", int(constants["viscous_rule"] == "log"))
        w.numbers("pseudo_inertia_basis", physical.PSEUDO_INERTIA_BASIS.reshape(10, 16))
        w.numbers("pseudo_inertia_inverse", physical.DUAL_INVERSE_FLAT)
    w.integers("saturation_aware", int(controller.saturation_aware))
    if controller.saturation_aware:
        w.numbers("torque_limits", controller.torque_limits)
    w.numbers("initial_estimates", controller.initial_state()[:p])
    return {"plan": plan, "law": declared.law.form, "estimates": list(param.names)}


def export_prepared(prepared, out: str | Path, *, overwrite: bool = True) -> Path:
    """Write the package of a prepared scenario (:func:`adaptrack.scenario.runner.prepare`) into ``out``.

    The folder is written beside ``out`` and renamed into place: never a partial package.

    Returns:
        The package folder.

    Raises:
        InvalidParameter: A controller, law, trajectory or model the library does not run; or
            ``out`` exists and is not an adaptrack export.

    """
    try:
        return _export_prepared(prepared, Path(out), overwrite)
    except Refused as exc:
        raise prepared.file.error(exc.field, f"adaptrack export: {exc}") from None


def _export_prepared(prepared, out: Path, overwrite: bool) -> Path:
    if out.exists() and (not out.is_dir() or (any(out.iterdir()) and not (out / MARKER).is_file())):
        raise InvalidParameter(f"export: {out} exists and is not an adaptrack export (give an empty or new folder)")
    if out.exists() and not overwrite:
        raise InvalidParameter(f"export: {out} exists")
    sims = prepared.simulations
    sim = sims[0]
    if sim.mode == "sampled":
        rate, source = sim.control_rate, "the scenario's sampled control_rate"
        integrator = sim.adaptation_integrator
    else:
        rate, source = 1.0 / sim.dt, "1/dt of the continuous scenario"
        integrator = "euler"
    if integrator != "euler":
        raise Refused(
            "simulation.adaptation_integrator",
            "the exported library integrates the estimates by explicit "
            "Euler over a sample "
            f"(adaptation_integrator: euler); the scenario asks for {integrator!r}",
        )
    robot = prepared.robot
    w = DataWriter()
    w.comment(f"adaptrack export of {prepared.file.path.name} ({prepared.file.name}); docs/deploy.md lists the keys")
    w.comment(f"control rate: {source}")
    w.numbers("rate", rate)
    w.numbers("period", 1.0 / rate)
    w.integers("nv", robot.nv)
    trajectory = _write_trajectory(w, prepared.trajectory)
    # Safety (docs/deploy.md): off by default, so the library's torques are the controller's own.
    w.word("safe_torque", "zero")
    w.integers("clamp_effort", 0)
    w.numbers("torque_rate_limit", 0.0)
    w.integers("first_command_zero", 0)
    w.numbers("position_margin", 0.5)
    w.numbers("velocity_factor", 3.0)
    models = _Models()
    body = DataWriter()
    body.lines = []
    described = []
    phase_times = [step * sim.dt for step in sim.plant.phase_steps] or [0.0]
    for controller in prepared.controllers:
        form = controller.declaration.form
        if form not in FORMS:
            raise Refused(
                "controller.type",
                f"controller '{controller.name}' ({form}) is not exported (exported: {', '.join(FORMS)})",
            )
        body.begin("controller", controller.name)
        body.word("form", form)
        body.numbers("lambda", controller.gains.Lambda)
        body.numbers("kd", controller.gains.K_D)
        info = {"name": controller.name, "form": form, "estimates": []}
        if form == "slotine_li":
            info.update(_slotine_li(body, controller, models))
        else:
            phase_models = _models_of(controller)
            body.integers("models", [models.index(m) for m in phase_models])
            body.numbers("phase_times", phase_times[: len(phase_models)] if len(phase_models) > 1 else [0.0])
            if form != "fixed_model":
                body.numbers("kp", controller.pd_gains.K_p)
                body.numbers("kv", controller.pd_gains.K_v)
        choice = getattr(controller, "model_choice", None)
        info["model"] = choice.as_dict() if choice is not None else "nominal"
        body.word("model_choice", json.dumps(info["model"], separators=(",", ":")).replace(" ", "_"))
        body.end()
        described.append(info)
    for i, model in enumerate(models.models):
        _write_model(w, f"m{i}", model)
    w.lines.extend(body.lines)
    manifest = {
        "format": "adaptrack-controller 1",
        "scenario": str(prepared.file.path),
        "robot": robot.name,
        "nv": robot.nv,
        "joints": [robot.model.names[i] for i in range(1, robot.model.njoints)],
        "rate": rate,
        "trajectory": trajectory,
        "controllers": described,
        "library": "build/libadaptrack_controller.so",
        "data": "controller.dat",
    }
    parent = out.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    try:
        (staging / "include" / "adaptrack").mkdir(parents=True)
        (staging / "src").mkdir()
        for header in ("controller.hpp", "pinocchio_calls.hpp"):
            shutil.copyfile(CPP_INCLUDE / header, staging / "include" / "adaptrack" / header)
        for name, where in (
            ("adaptrack_controller.h", "include"),
            ("adaptrack_controller.hpp", "include"),
            ("adaptrack_controller.cpp", "src"),
            ("CMakeLists.txt", "."),
            ("Makefile", "."),
        ):
            shutil.copyfile(TEMPLATES / name, staging / where / name)
        shutil.copyfile(robot.urdf_path, staging / "robot.urdf")
        (staging / "controller.dat").write_text(w.text())
        (staging / MARKER).write_text(json.dumps(manifest, indent=2) + "\n")
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=parent))
            os.replace(out, old / "package")
            os.replace(staging, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return out


def export(scenario: str | Path, out: str | Path, overrides=()) -> Path:
    """``adaptrack export SCENARIO --out DIR``: resolve the scenario (a file or a bundled name), write the package."""
    from adaptrack.bundled import resolve_scenario
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    file = load_scenario(resolve_scenario(scenario), overrides)
    prepared = prepare(file, Path(out))
    return export_prepared(prepared, out)


def export_command(prepared, out: str | Path, build: bool = False) -> list[str]:
    """What ``adaptrack export`` does after loading the scenario: write (and build); the lines to print."""
    from adaptrack.deploy.compiler import build as compile_package

    folder = export_prepared(prepared, out)
    lines = [f"wrote {folder} (controllers: {', '.join(c.name for c in prepared.controllers)})"]
    if build:
        lines.append(f"built {compile_package(folder)}")
    else:
        lines.append(
            f"build it: make -C {folder}  (or cmake -S {folder} -B {folder}/build && cmake --build {folder}/build)"
        )
    return lines
