"""The plant of a scenario: its payload phases' true models and the simulation's realism options.

Part of :func:`adaptrack.scenario.runner.prepare`'s second validation pass: the ``plant`` section (joint
friction, armature, saturation, noise, the MuJoCo plant's settings) and the simulation's mode,
checked against the robot, as the keywords of :class:`~adaptrack.sim.simulation.Simulation`.
"""

from __future__ import annotations

import numpy as np

from adaptrack.errors import AdaptrackError
from adaptrack.model.robots import Robot
from adaptrack.scenario.files import ScenarioFile
from adaptrack.sim.simulation import Plant

__all__ = ["plant_models", "realism", "realism_field"]


def plant_models(file: ScenarioFile, robot: Robot, payloads) -> tuple:
    """The plant's true model of each payload phase (what ``model: true`` believes)."""
    realism_ = realism(file, robot)
    try:
        plant = Plant(robot, payloads, file.scenario.simulation.dt, coulomb=realism_["coulomb"],
                      coulomb_epsilon=realism_["coulomb_epsilon"], armature=realism_["armature"])
    except AdaptrackError as exc:
        raise file.error(realism_field(str(exc)), str(exc)) from None
    return tuple(dyn.model for dyn in plant.dynamics)


def realism(file: ScenarioFile, robot: Robot) -> dict:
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
            raise file.error(
                "plant.saturation", f"needs positive URDF effort limits on every joint, got {limits.tolist()}"
            )
    noise = plant.sensor_noise
    options = {
        "mode": sim.mode,
        "control_rate": sim.control_rate,
        "adaptation_integrator": sim.adaptation_integrator,
        "saturation": plant.saturation,
        "sensor_noise": None if noise is None else (noise.q, noise.dq),
        "torque_noise": plant.torque_noise,
        "seed": sc.seed,
        "coulomb": plant.coulomb
        if plant.coulomb is None or isinstance(plant.coulomb, str)
        else np.asarray(plant.coulomb, float),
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
    from adaptrack.engines.mujoco_plant import MujocoSettings

    plant, sim = file.scenario.plant, file.scenario.simulation
    frictionloss: np.ndarray | list[float] | None = plant.frictionloss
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


def realism_field(message: str) -> str:
    """The scenario field a plant option's error message is about."""
    for key, field_name in (("control period", "simulation.control_rate"), ("control_rate", "simulation.control_rate"),
                            ("coulomb", "plant.coulomb"), ("armature", "plant.armature"),
                            ("saturation", "plant.saturation"), ("diagnostics", "outputs.diagnostics_window")):
        if key in message:
            return field_name
    return "simulation"
