"""The ``mujoco`` engine: the plant integrated by MuJoCo, the controller sampled (natively where it can).

The MuJoCo plant (:mod:`adaptrack.engines.mujoco_plant`, built from the same URDF) is another plant,
not another way of integrating the Pinocchio one, so this engine applies exactly to the
problems that carry one (``Simulation(..., plant=MujocoSettings(...))``, ``plant.engine: mujoco``), and
the other engines refuse those. The loop is :func:`~adaptrack.engines.stepped.stepped_loop`: a robot
driver's loop at the control rate — plan ``native_step``: the controller's sample
(:mod:`adaptrack.engines.native_step`) and MuJoCo's ``mj_step`` in one C++ loop, where the native
engine holds the controller; plan ``step_api``: :meth:`StepController.step` from Python, the
plan's note saying why.
"""

from __future__ import annotations

import importlib.util
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator

from adaptrack.engines.base import Engine, LoopOutcome, Plan, Problem
from adaptrack.engines.plants import PlantEntry, PlantOptionError, PlantRequest, register_plant
from adaptrack.engines.registry import register
from adaptrack.engines.stepped import run_stepped
from adaptrack.schema_types import RATE_LIMIT, Flag, Real, Strict, Vector, bounded, finite

__all__ = ["MujocoEngine", "MujocoOptions"]


class MujocoEngine(Engine):
    """MuJoCo's integrator on the MuJoCo plant; the controller sampled (its native sample, else its step API)."""

    name = "mujoco"
    order = 30
    description = (
        "the MuJoCo plant (plant.engine: mujoco): MuJoCo's step and the controller's sample in one C++ loop "
        "where the native engine holds the controller, else the controller's step API"
    )

    def unavailable(self) -> str | None:
        if importlib.util.find_spec("mujoco") is None:
            return "mujoco is not installed (pip install 'adaptrack[mujoco]')"
        return None

    def plan(self, problem: Problem) -> Plan | str:
        if problem.external_plant is None or problem.external_plant.engine != self.name:
            return "the plant is not MuJoCo's (the MuJoCo plant is chosen by plant.engine: mujoco)"
        reason = native_step_refusal(problem)
        if reason is None:
            return Plan(
                self.name,
                "native_step",
                rank=0,
                note="MuJoCo steps the plant; the controller's sample in C++ (the native bridge) each sample",
            )
        return Plan(
            self.name,
            "step_api",
            rank=0,
            note=f"MuJoCo steps the plant; StepController.step each sample (not native: {reason})",
        )

    def run(self, problem: Problem, plan: Plan, progress=None) -> LoopOutcome:
        bridge = None
        if plan.name == "native_step":
            from adaptrack.engines import native

            bridge = native.bridge()
            assert bridge is not None  # (the plan said it is loaded)
        return run_stepped(problem, progress, bridge)


def native_step_refusal(problem: Problem) -> str | None:
    """Why the MuJoCo loop keeps the Python step API for ``problem`` (``None``: the native sample applies).

    The native sample (:mod:`adaptrack.engines.native_step`) holds the plain native loops'
    controllers with Euler adaptation, when the native bridge is loaded (built first if needed;
    ``ADAPTRACK_NATIVE=off``: never; ``build``: an error when it cannot be built).
    """
    from adaptrack.engines import native
    from adaptrack.engines.native_step import refusal

    reason = refusal(problem.controller, problem.adaptation_integrator)
    if reason is not None:
        return reason
    unavailable = native.unavailable()  # (raises with ADAPTRACK_NATIVE=build when it cannot be built)
    if unavailable is not None:
        return f"native bridge unavailable: {unavailable}"
    return None


register(MujocoEngine())


class MujocoOptions(Strict):
    """The MuJoCo plant's own fields of a scenario's ``plant`` section (``plant.engine: mujoco``)."""

    integrator: Literal["implicitfast", "rk4", "euler"] | None = Field(
        None, description="mujoco: MuJoCo's integrator (default implicitfast)"
    )
    timestep: (
        Annotated[Real, Field(gt=0, le=0.1, description="mujoco: MuJoCo's step [s] (default simulation.dt)")] | None
    ) = None
    damping: Vector | None = Field(None, description="mujoco: joint damping [N m s/rad] per joint (default the URDF's)")
    frictionloss: Vector | None = Field(None, description="mujoco: dry joint friction [N m] per joint (default none)")
    ctrlrange: Flag | None = Field(
        None, description="mujoco: clip the motors at the URDF effort limits (default: as plant.saturation, off)"
    )
    contacts: Flag | None = Field(None, description="mujoco: keep MuJoCo's contact solver on (default false)")

    _check_finite = field_validator("timestep", "damping", "frictionloss", mode="before")(finite)
    _check_bounded = field_validator("damping", "frictionloss")(bounded(RATE_LIMIT))


#: At most this many MuJoCo steps per simulation step (``simulation.dt / plant.timestep``).
MAX_MUJOCO_SUBSTEPS = 1_000_000


def _plant_keywords(request: PlantRequest) -> dict:
    """The MuJoCo plant's settings (``plant.engine: mujoco``), the controller sampled.

    The controller runs at ``simulation.control_rate``, or at 1/``simulation.dt`` when the
    scenario is continuous (``dt`` is then the control period and the logging step); MuJoCo steps
    at ``plant.timestep`` (default ``dt``). ``plant.coulomb`` becomes MuJoCo's ``frictionloss``
    (its exact dry friction; the Pinocchio plant's tanh smoothing does not apply).
    """
    from adaptrack.engines.mujoco_plant import MujocoSettings

    plant, options, sim, robot = request.plant, request.options, request.simulation, request.robot
    try:
        import mujoco  # noqa: F401
    except ImportError:
        raise PlantOptionError(
            "plant.engine",
            "'mujoco' needs the mujoco package, which is not installed: "
            "pip install 'adaptrack[mujoco]' (or use engine 'pinocchio')",
        ) from None
    nv = robot.nv
    for key in ("damping", "frictionloss"):
        value = getattr(options, key)
        if value is not None:
            if len(value) != nv:
                raise PlantOptionError(f"plant.{key}", f"expected {nv} values (one per joint), got {len(value)}")
            if any(v < 0 for v in value):
                raise PlantOptionError(f"plant.{key}", f"values must be >= 0, got {value}")
    if plant.coulomb is not None and options.frictionloss is not None:
        raise PlantOptionError(
            "plant.frictionloss", "give 'frictionloss' or 'coulomb' (MuJoCo's frictionloss then), not both"
        )
    frictionloss = options.frictionloss
    if plant.coulomb is not None:
        frictionloss = np.asarray(robot.model.friction, float) if plant.coulomb == "urdf" else plant.coulomb
    timestep = float(options.timestep) if options.timestep is not None else float(sim.dt)
    ratio = sim.dt / timestep
    if not ratio <= MAX_MUJOCO_SUBSTEPS:  # (a denormal step: dt / timestep overflows)
        raise PlantOptionError(
            "plant.timestep",
            f"{timestep:g} s is more than {MAX_MUJOCO_SUBSTEPS:g} MuJoCo steps "
            f"per simulation.dt = {sim.dt:g} s (choose dt / k with k <= {MAX_MUJOCO_SUBSTEPS:g})",
        )
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        raise PlantOptionError(
            "plant.timestep",
            f"{timestep:g} s must divide simulation.dt = {sim.dt:g} s (choose dt / k, e.g. {sim.dt / 2:g})",
        )
    settings = MujocoSettings(
        integrator=options.integrator or "implicitfast",  # (the defaults as _shown_defaults says them)
        timestep=timestep,
        armature=None if plant.armature is None else tuple(plant.armature),
        damping=None if options.damping is None else tuple(options.damping),
        frictionloss=None if frictionloss is None else tuple(float(v) for v in frictionloss),
        ctrlrange=bool(plant.saturation) if options.ctrlrange is None else options.ctrlrange,
        contacts=bool(options.contacts),
    )
    if plant.saturation and not settings.ctrlrange:
        raise PlantOptionError("plant.ctrlrange", "plant.saturation needs the motors' ctrlrange (true)")
    return {
        "mode": "sampled",
        "control_rate": sim.control_rate if sim.mode == "sampled" else 1.0 / float(sim.dt),
        "saturation": False,  # MuJoCo's ctrlrange clips
        "coulomb": None,
        "plant": settings,
    }


def _shown_defaults(scenario: dict) -> dict:
    """Each MuJoCo option as :func:`_plant_keywords` resolves it when the scenario leaves it out."""
    return {
        "integrator": "implicitfast",
        "timestep": scenario["simulation"]["dt"],
        "ctrlrange": bool((scenario.get("plant") or {}).get("saturation")),
        "contacts": False,
    }


register_plant(
    PlantEntry(
        "mujoco",
        _plant_keywords,
        options=MujocoOptions,
        defaults=_shown_defaults,
        order=10,
        summary="MuJoCo's own compile of the URDF and its integrator; the controller sampled",
    )
)
