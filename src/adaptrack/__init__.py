"""adaptrack: Slotine–Li adaptive tracking control of n-DOF URDF arms, on Pinocchio.

The main names, re-exported for convenience::

    from adaptrack import load_robot, ParameterSpace, Parameterization, SlotineLi, Gradient
    from adaptrack import Gains, sines, Simulation, Payload, ScheduledPayload

Scenario files and the command line live in :mod:`adaptrack.scenario`, :mod:`adaptrack.runner`
and :mod:`adaptrack.cli`; the meshcat viewer in :mod:`adaptrack.viz` (imported on demand).
"""

from importlib.metadata import PackageNotFoundError, version

from .adaptation import AdaptationLaw, Gradient
from .controllers import ComputedTorque, Controller, PDGravity, SlotineLi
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
from .parameters import INERTIAL_NAMES, ParameterSpace, Parameterization
from .regressor import Dynamics
from .results import Metrics, Result
from .robots import Payload, Robot, RobotInfo, available_robots, load_robot
from .simulation import Plant, ScheduledPayload, Simulation, simulate
from .trajectories import Quintic, Setpoint, SineSum, Trajectory, sines

try:
    __version__ = version("adaptrack")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0"

__all__ = [
    "INERTIAL_NAMES",
    "AdaptationLaw",
    "AdaptrackError",
    "ComputedTorque",
    "Controller",
    "Dynamics",
    "Gains",
    "Gradient",
    "InvalidInertia",
    "InvalidParameter",
    "Metrics",
    "ModelError",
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
