"""Exceptions of adaptrack.

Every error the toolkit raises for a user mistake derives from :class:`AdaptrackError`, so that
the command line can turn it into one clear line and a non-zero exit code.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "AdaptrackError",
    "InvalidInertia",
    "InvalidParameter",
    "ModelError",
    "NameNotFound",
    "OutputError",
    "ScenarioError",
    "SimulationDiverged",
    "StiffnessError",
    "UnsupportedJoint",
]


def _format_choices(choices: Iterable[str], limit: int = 40) -> str:
    items = list(choices)
    shown = ", ".join(items[:limit])
    if len(items) > limit:
        shown += f", ... ({len(items) - limit} more)"
    return shown


class AdaptrackError(Exception):
    """Root of every error raised by adaptrack for bad input or a failed run."""


class ModelError(AdaptrackError):
    """A robot description that the toolkit cannot use."""


class UnsupportedJoint(ModelError):
    """A joint type the toolkit does not handle (floating base, continuous, spherical...).

    Attributes:
        joint: Name of the offending joint.
        joint_type: Pinocchio's short name of the joint model.
    """

    def __init__(self, joint: str, joint_type: str, reason: str):
        self.joint = joint
        self.joint_type = joint_type
        super().__init__(f"joint '{joint}' ({joint_type}): {reason}")


class InvalidInertia(ModelError):
    """A body inertia that no rigid body can have.

    Attributes:
        body: Name of the link (or payload) carrying the inertia.
    """

    def __init__(self, body: str, reason: str):
        self.body = body
        super().__init__(f"non-physical inertia of '{body}': {reason}")


class NameNotFound(AdaptrackError, KeyError):
    """An unknown joint, frame, robot or parameter name; lists the valid names.

    Attributes:
        kind: What was looked up ("joint", "frame", "robot", "parameter").
        name: The name that was not found.
        choices: The valid names.
    """

    def __init__(self, kind: str, name: str, choices: Iterable[str]):
        self.kind = kind
        self.name = name
        self.choices = list(choices)
        super().__init__(f"unknown {kind} '{name}'; valid: {_format_choices(self.choices)}")

    def __str__(self) -> str:  # KeyError would quote the message otherwise
        return str(self.args[0])


class InvalidParameter(AdaptrackError, ValueError):
    """A gain, parameterization or trajectory setting out of its allowed range."""


class StiffnessError(InvalidParameter):
    """Gains too stiff for the fixed-step integrator at the chosen step."""


class ScenarioError(AdaptrackError):
    """A scenario file that does not validate; the message names file, field and line."""


class OutputError(AdaptrackError):
    """An output folder that cannot be written (a file in the way, read-only, disk full...)."""


class SimulationDiverged(AdaptrackError):
    """A simulation produced NaN or inf (or, in the sampled / noisy modes, a state beyond ``bound``).

    Attributes:
        time: Simulated time in [s] of the first non-finite value.
        quantity: Which state went non-finite ("q", "dq", "theta_hat", "tau").
        index_name: Joint (or parameter) name of the first non-finite entry.
        result: The partial :class:`adaptrack.sim.simulation.Result` up to the last finite sample.
    """

    def __init__(self, time: float, quantity: str, index_name: str, result=None, *, bound: float | None = None):
        self.time = time
        self.quantity = quantity
        self.index_name = index_name
        self.result = result
        self.bound = bound
        what = "is not finite" if bound is None else f"exceeds {bound:g} in magnitude"
        super().__init__(f"simulation diverged at t = {time:.6g} s: {quantity} of '{index_name}' {what}")
