"""The Pinocchio plant: the nominal robot plus a schedule of payloads, integrated with RK4 by the engines.

Payload events (attach at ``t_on``, detach at ``t_off``) take effect at the first step boundary
at or after the event time, so that RK4 never integrates across a jump of the plant. Each
payload phase has its own true model (:class:`~adaptrack.model.regressor.Dynamics`, with the joint
friction that Pinocchio's ABA does not apply) and its own true parameter vector.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from adaptrack.errors import InvalidParameter
from adaptrack.model.parameters import DEFAULT_COULOMB_EPSILON, ParameterSpace
from adaptrack.model.regressor import Dynamics
from adaptrack.model.robots import Payload, Robot

__all__ = ["Plant", "ScheduledPayload"]


@dataclass(frozen=True)
class ScheduledPayload:
    """A payload attached from ``t_on`` until ``t_off`` (seconds; ``inf``: never detached)."""

    payload: Payload
    t_on: float = 0.0
    t_off: float = math.inf

    def __post_init__(self) -> None:
        if not (math.isfinite(self.t_on) and self.t_on >= 0.0):
            raise InvalidParameter(f"payload '{self.payload.name}': t_on must be >= 0 s, got {self.t_on}")
        if not self.t_off > self.t_on:
            raise InvalidParameter(
                f"payload '{self.payload.name}': t_off ({self.t_off}) must be after t_on ({self.t_on})"
            )

    def attached(self, t: float) -> bool:
        """Whether the payload is attached at time ``t``."""
        return self.t_on <= t < self.t_off


class Plant:
    r"""The true arm: the nominal robot plus a schedule of payloads.

    Args:
        robot: The nominal robot.
        payloads: Scheduled payloads.
        dt: Step used to snap events onto the grid [s].
        space: Parameter space of :attr:`theta` (default: the robot's default layout; the
            simulation passes the controller's, which may have Coulomb / armature blocks).
        coulomb: Coulomb friction per joint [N m], or ``"urdf"`` for the URDF's
            ``<dynamics friction>`` (``model.friction``); ``None`` (default): none.
        coulomb_epsilon: :math:`\varepsilon_p` [rad/s] of :math:`f_c\tanh(\dot q/\varepsilon_p)`.
        armature: Joint armature per joint [kg m^2] (default: the URDF's, usually zero).

    Attributes:
        phases: Sorted step indices at which the set of attached payloads changes, starting at 0.
        dynamics: Dynamics of the true model of each phase.
        theta: Full true parameter vector of each phase.
    """

    def __init__(
        self,
        robot: Robot,
        payloads: Sequence[ScheduledPayload] = (),
        dt: float = 1e-3,
        *,
        space: ParameterSpace | None = None,
        coulomb: np.ndarray | None = None,
        coulomb_epsilon: float = DEFAULT_COULOMB_EPSILON,
        armature: np.ndarray | None = None,
    ):
        self.robot = robot
        self.payloads = tuple(payloads)
        for item in self.payloads:
            robot.frame_id(item.payload.frame)  # fails early, listing the frames
        space = ParameterSpace.for_robot(robot) if space is None else space
        nv = robot.nv
        if isinstance(coulomb, str):
            if coulomb != "urdf":
                raise InvalidParameter(f"coulomb: a list of N m per joint or 'urdf', got {coulomb!r}")
            coulomb = np.asarray(robot.model.friction, dtype=float).copy()
        self.coulomb = None if coulomb is None else _joint_vector("coulomb", coulomb, nv, robot)
        self.armature = None if armature is None else _joint_vector("armature", armature, nv, robot)
        if not (math.isfinite(coulomb_epsilon) and coulomb_epsilon > 0):
            raise InvalidParameter(f"coulomb_epsilon must be > 0 rad/s, got {coulomb_epsilon}")
        self.coulomb_epsilon = float(coulomb_epsilon)
        events = {0}
        for item in self.payloads:
            for t in (item.t_on, item.t_off):
                if math.isfinite(t):
                    events.add(int(math.ceil(t / dt - 1e-9)))
        self.phase_steps = sorted(events)
        self.dynamics: list[Dynamics] = []
        self.theta: list[np.ndarray] = []
        self.attached: list[tuple[int, ...]] = []
        for step in self.phase_steps:
            t = step * dt
            active = tuple(i for i, item in enumerate(self.payloads) if item.attached(t + 1e-12))
            model = robot.with_payloads(self.payloads[i].payload for i in active)
            if self.coulomb is not None:
                model.friction[:] = self.coulomb
            if self.armature is not None:
                model.armature[:] = self.armature
            self.attached.append(active)
            eps = self.coulomb_epsilon if self.coulomb is not None else None
            self.dynamics.append(Dynamics(model, friction_epsilon=eps))
            self.theta.append(space.theta_of(model))

    def uniform_friction(self) -> tuple[np.ndarray, np.ndarray | None, float] | None:
        r"""``(damping, coulomb or None, eps_p)`` shared by every payload phase, or ``None`` if they differ.

        The compiled loops hold the plant's joint friction
        :math:`B\dot q + f_c\tanh(\dot q/\varepsilon_p)` once for the whole run.
        """
        first = self.dynamics[0]
        for dyn in self.dynamics[1:]:
            same_coulomb = (dyn.coulomb is None) == (first.coulomb is None) and (
                dyn.coulomb is None or (first.coulomb is not None and np.array_equal(dyn.coulomb, first.coulomb))
            )
            if not (np.array_equal(dyn.damping, first.damping) and same_coulomb):
                return None
        return first.damping, first.coulomb, first.coulomb_smoothing

    def phase_index(self, step: int) -> int:
        """Index of the phase that step ``step`` belongs to."""
        return int(np.searchsorted(self.phase_steps, step, side="right") - 1)


def _joint_vector(label: str, value, nv: int, robot: Robot) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(nv, float(array))
    if array.shape != (nv,) or not np.all(np.isfinite(array)) or np.any(array < 0):
        raise InvalidParameter(
            f"{label}: expected {nv} finite values >= 0 (joints {', '.join(robot.joint_names)}), got {value}"
        )
    return array
