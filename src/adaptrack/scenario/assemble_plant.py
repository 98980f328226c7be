"""The plant of a scenario: its payload phases' true models and the simulation's realism options.

Part of :func:`adaptrack.scenario.runner.prepare`'s second validation pass: the ``plant`` section (joint
friction, armature, saturation, noise, and the options of the plant that simulates the arm, built by
its entry of :mod:`adaptrack.engines.plants`) and the options of the ``simulation`` section,
checked against the robot, as the keywords of :class:`~adaptrack.sim.simulation.Simulation`.
"""

from __future__ import annotations

import numpy as np

from adaptrack.engines.plants import PlantOptionError, PlantRequest, plant_entry
from adaptrack.errors import AdaptrackError
from adaptrack.model.robots import Robot
from adaptrack.scenario.files import ScenarioFile
from adaptrack.sim.simulation import Plant

__all__ = ["plant_models", "realism", "realism_field"]


def plant_models(file: ScenarioFile, robot: Robot, payloads) -> tuple:
    """The plant's true model of each payload phase (what ``model: true`` believes)."""
    realism_ = realism(file, robot)
    try:
        plant = Plant(
            robot,
            payloads,
            file.scenario.simulation.dt,
            coulomb=realism_["coulomb"],
            coulomb_epsilon=realism_["coulomb_epsilon"],
            armature=realism_["armature"],
        )
    except AdaptrackError as exc:
        raise file.error(realism_field(str(exc)), str(exc)) from None
    return tuple(dyn.model for dyn in plant.dynamics)


def realism(file: ScenarioFile, robot: Robot) -> dict:
    """Simulation keywords of the ``plant``, ``simulation`` and ``outputs.diagnostics`` sections.

    The ``simulation`` section's are its fields by name
    (:meth:`~adaptrack.scenario.schema.SimulationSpec.simulation_keywords`).
    """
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
            raise file.error(
                "plant.saturation", f"needs positive URDF effort limits on every joint, got {limits.tolist()}"
            )
    window = sc.outputs.diagnostics_window
    if "diagnostics_window" in sc.outputs.model_fields_set and window > sim.duration:
        raise file.error(
            "outputs.diagnostics_window",
            f"{window:g} s is longer than the run "
            f"(simulation.duration = {sim.duration:g} s); give at most the duration",
        )
    noise = plant.sensor_noise
    options = {
        **sim.simulation_keywords(),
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
    entry = plant_entry(plant.engine)
    own = None
    if entry.options is not None:
        own = entry.options(**{key: getattr(plant, key) for key in entry.options.model_fields})
    try:
        options.update(entry.build(PlantRequest(robot, plant, own, sim, dict(options))))
    except PlantOptionError as exc:
        raise file.error(exc.field_name, str(exc)) from None
    return options


def realism_field(message: str) -> str:
    """The scenario field a plant option's error message is about."""
    for key, field_name in (
        ("control period", "simulation.control_rate"),
        ("control_rate", "simulation.control_rate"),
        ("coulomb", "plant.coulomb"),
        ("armature", "plant.armature"),
        ("saturation", "plant.saturation"),
        ("diagnostics", "outputs.diagnostics_window"),
    ):
        if key in message:
            return field_name
    return "simulation"
