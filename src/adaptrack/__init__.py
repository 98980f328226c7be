"""adaptrack: Slotine–Li adaptive tracking control of n-DOF URDF arms, on Pinocchio.

The main names, re-exported for convenience::

    from adaptrack import load_robot, ParameterSpace, Parameterization, SlotineLi, Gradient
    from adaptrack import Gains, sines, Simulation, Payload, ScheduledPayload

Scenario files and the command line live in :mod:`adaptrack.scenario.files`, :mod:`adaptrack.scenario.runner`
and :mod:`adaptrack.cli.main`; the meshcat viewer in :mod:`adaptrack.viz` (imported on demand).

The names are imported on first use (PEP 562), so ``import adaptrack.cli.main`` or
``import adaptrack.errors`` does not pay for Pinocchio and pydantic until a command
needs them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: Public name -> the submodule that defines it.
_EXPORTS = {
    "AdaptationLaw": "control.laws",
    "Gradient": "control.laws",
    "ComputedTorque": "control",
    "Controller": "control",
    "FixedModel": "control",
    "PD": "control",
    "PDGravity": "control",
    "SlotineLi": "control",
    "StepController": "control",
    "AdaptrackError": "errors",
    "InvalidInertia": "errors",
    "InvalidParameter": "errors",
    "ModelError": "errors",
    "NameNotFound": "errors",
    "ScenarioError": "errors",
    "SimulationDiverged": "errors",
    "StiffnessError": "errors",
    "UnsupportedJoint": "errors",
    "Gains": "control.gains",
    "StiffnessWarning": "control.gains",
    "check_step": "control.gains",
    "INERTIAL_NAMES": "model.parameters",
    "ParameterSpace": "model.parameters",
    "Parameterization": "model.parameters",
    "Dynamics": "model.regressor",
    "Metrics": "sim.results",
    "Result": "sim.results",
    "Payload": "model.robots",
    "Robot": "model.robots",
    "RobotInfo": "model.robots",
    "available_robots": "model.robots",
    "load_robot": "model.robots",
    "MujocoPlant": "engines.mujoco_plant",
    "MujocoSettings": "engines.mujoco_plant",
    "Plant": "sim.simulation",
    "ScheduledPayload": "sim.simulation",
    "Simulation": "sim.simulation",
    "simulate": "sim.simulation",
    "Quintic": "control.trajectories",
    "Setpoint": "control.trajectories",
    "SineSum": "control.trajectories",
    "Trajectory": "control.trajectories",
    "sines": "control.trajectories",
}

if TYPE_CHECKING:  # what the lazy names are, for type checkers and IDEs
    from adaptrack.control import PD, ComputedTorque, Controller, FixedModel, PDGravity, SlotineLi, StepController
    from adaptrack.control.gains import Gains, StiffnessWarning, check_step
    from adaptrack.control.laws import AdaptationLaw, Gradient
    from adaptrack.control.trajectories import Quintic, Setpoint, SineSum, Trajectory, sines
    from adaptrack.engines.mujoco_plant import MujocoPlant, MujocoSettings
    from adaptrack.errors import (
        AdaptrackError,
        InvalidInertia,
        InvalidParameter,
        ModelError,
        NameNotFound,
        ScenarioError,
        SimulationDiverged,
        StiffnessError,
        UnsupportedJoint,
    )
    from adaptrack.model.parameters import INERTIAL_NAMES, Parameterization, ParameterSpace
    from adaptrack.model.regressor import Dynamics
    from adaptrack.model.robots import Payload, Robot, RobotInfo, available_robots, load_robot
    from adaptrack.sim.results import Metrics, Result
    from adaptrack.sim.simulation import Plant, ScheduledPayload, Simulation, simulate

__all__ = [
    "INERTIAL_NAMES",
    "PD",
    "AdaptationLaw",
    "AdaptrackError",
    "ComputedTorque",
    "Controller",
    "Dynamics",
    "FixedModel",
    "Gains",
    "Gradient",
    "InvalidInertia",
    "InvalidParameter",
    "Metrics",
    "ModelError",
    "MujocoPlant",
    "MujocoSettings",
    "NameNotFound",
    "PDGravity",
    "ParameterSpace",
    "Parameterization",
    "Payload",
    "Plant",
    "Quintic",
    "Result",
    "Robot",
    "RobotInfo",
    "ScenarioError",
    "ScheduledPayload",
    "Setpoint",
    "Simulation",
    "SimulationDiverged",
    "SineSum",
    "SlotineLi",
    "StepController",
    "StiffnessError",
    "StiffnessWarning",
    "Trajectory",
    "UnsupportedJoint",
    "__version__",
    "available_robots",
    "check_step",
    "load_robot",
    "simulate",
    "sines",
]


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import PackageNotFoundError, version

        try:
            value = version("adaptrack")
        except PackageNotFoundError:  # running from a source tree without installation
            value = "0.0.0"
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    else:
        raise AttributeError(f"module 'adaptrack' has no attribute {name!r}")
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
