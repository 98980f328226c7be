"""adaptrack: Slotine–Li adaptive tracking control of n-DOF URDF arms, on Pinocchio.

The main names, re-exported for convenience::

    from adaptrack import load_robot, ParameterSpace, Parameterization, SlotineLi, Gradient
    from adaptrack import Gains, sines, Simulation, Payload, ScheduledPayload

Scenario files and the command line live in :mod:`adaptrack.scenario`, :mod:`adaptrack.runner`
and :mod:`adaptrack.cli`; the meshcat viewer in :mod:`adaptrack.viz` (imported on demand).

The names are imported on first use (PEP 562), so ``import adaptrack.cli`` or
``import adaptrack.errors`` does not pay for Pinocchio, Numba and pydantic until a command
needs them.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: Public name -> the submodule that defines it.
_EXPORTS = {
    "AdaptationLaw": "adaptation",
    "Gradient": "adaptation",
    "ComputedTorque": "controllers",
    "Controller": "controllers",
    "FixedModel": "controllers",
    "PD": "controllers",
    "PDGravity": "controllers",
    "SlotineLi": "controllers",
    "StepController": "controllers",
    "AdaptrackError": "errors",
    "InvalidInertia": "errors",
    "InvalidParameter": "errors",
    "ModelError": "errors",
    "NameNotFound": "errors",
    "ScenarioError": "errors",
    "SimulationDiverged": "errors",
    "StiffnessError": "errors",
    "UnsupportedJoint": "errors",
    "Gains": "gains",
    "StiffnessWarning": "gains",
    "check_step": "gains",
    "INERTIAL_NAMES": "parameters",
    "ParameterSpace": "parameters",
    "Parameterization": "parameters",
    "Dynamics": "regressor",
    "Metrics": "results",
    "Result": "results",
    "Payload": "robots",
    "Robot": "robots",
    "RobotInfo": "robots",
    "available_robots": "robots",
    "load_robot": "robots",
    "MujocoPlant": "mujoco_plant",
    "MujocoSettings": "mujoco_plant",
    "Plant": "simulation",
    "ScheduledPayload": "simulation",
    "Simulation": "simulation",
    "simulate": "simulation",
    "Quintic": "trajectories",
    "Setpoint": "trajectories",
    "SineSum": "trajectories",
    "Trajectory": "trajectories",
    "sines": "trajectories",
}

if TYPE_CHECKING:  # what the lazy names are, for type checkers and IDEs
    from .adaptation import AdaptationLaw, Gradient
    from .controllers import PD, ComputedTorque, Controller, FixedModel, PDGravity, SlotineLi, StepController
    from .mujoco_plant import MujocoPlant, MujocoSettings
    from .errors import (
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
    from .gains import Gains, StiffnessWarning, check_step
    from .parameters import INERTIAL_NAMES, Parameterization, ParameterSpace
    from .regressor import Dynamics
    from .results import Metrics, Result
    from .robots import Payload, Robot, RobotInfo, available_robots, load_robot
    from .simulation import Plant, ScheduledPayload, Simulation, simulate
    from .trajectories import Quintic, Setpoint, SineSum, Trajectory, sines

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
