"""What every engine shares: the problem it is given, the plan it answers with, what it returns.

An engine is a module under :mod:`adaptrack.engines` holding one :class:`Engine`. Given a
:class:`Problem` (a declared controller, a plant, the desired motion on the grid, the mode), it
says whether it can run it (:meth:`Engine.plan`: a :class:`Plan`, or the reason it cannot) and
runs it (:meth:`Engine.run`), returning the logged arrays as a :class:`LoopOutcome`. It never
builds the :class:`~adaptrack.sim.results.Result`: that is the run layer's
(:class:`~adaptrack.sim.simulation.Simulation`), the same for every engine.

The desired motion is not held for the whole run: engines ask for it a chunk of steps at a
time (:meth:`Problem.desired`, :meth:`Problem.desired_midpoints`, :meth:`Problem.desired_table`,
at most :data:`CHUNK_STEPS` steps each), so a run's memory is its logged states and torques
plus a bounded window, whatever its duration.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from adaptrack.control import Controller
    from adaptrack.control.trajectories import Trajectory
    from adaptrack.engines.plant import Plant

__all__ = ["CHUNK_STEPS", "Divergence", "Engine", "LoopOutcome", "Plan", "Problem"]

#: Steps per chunk of desired motion the engines request (bounds the memory of a run's window).
CHUNK_STEPS = 4096


class ExternalPlant(Protocol):
    """What the engines read of a plant other than Pinocchio's (:mod:`adaptrack.engines.plants`)."""

    engine: str  #: the engine that steps it
    label: str  #: how messages name it ("MuJoCo's")


@dataclass
class Problem:
    r"""One closed-loop run as the engines see it (built by the simulation, read-only for them).

    Attributes:
        controller: The controller (its :attr:`~adaptrack.control.Controller.declaration`
            says what it is).
        plant: The true arm, :class:`~adaptrack.engines.plant.Plant` (Pinocchio RK4).
        trajectory: The desired motion (:class:`~adaptrack.control.trajectories.Trajectory`).
        joint_names: Joint names, for messages.
        dt: Integration step [s].
        n_samples: Logged samples (steps + 1).
        q0, dq0: Initial state, shape (nv,).
        mode: ``"continuous"`` or ``"sampled"``.
        control_steps: Steps ``dt`` per control period (1 in the continuous mode).
        control_rate: f_c [Hz] of the sampled mode (``None`` in the continuous mode).
        adaptation_integrator: Sampled mode: ``"euler"`` or ``"rk4"``.
        torque_limits: Effort limits [N m] of the saturated plant, shape (nv,), or ``None``.
        noise: ``(q [rad], dq [rad/s], torque factor)`` per control sample (per step in the
            continuous mode), each shape (samples, nv) or ``None``.
        ideal: No saturation, no noise, continuous: the lesson's loop.
        bound: ``|state|`` beyond which the noisy / sampled loops report divergence
            (``None``: only non-finite values count).
        external_plant: The plant an engine other than the Pinocchio RK4 steps (e.g. the MuJoCo
            plant, :class:`~adaptrack.engines.mujoco_plant.MujocoPlant`), with its plant model's
            ``engine`` and ``label`` (:mod:`adaptrack.engines.plants`); then only that engine
            applies. ``None``: the Pinocchio plant.
    """

    controller: Controller
    plant: Plant
    trajectory: Trajectory
    joint_names: tuple[str, ...]
    dt: float
    n_samples: int
    q0: np.ndarray
    dq0: np.ndarray
    mode: str = "continuous"
    control_steps: int = 1
    control_rate: float | None = None
    adaptation_integrator: str = "euler"
    torque_limits: np.ndarray | None = None
    noise: tuple = (None, None, None)
    ideal: bool = True
    bound: float | None = None
    external_plant: ExternalPlant | None = None

    @property
    def nv(self) -> int:
        """Joints."""
        return self.q0.size

    @property
    def sampled(self) -> bool:
        """Whether the controller runs at sample instants (zero-order hold)."""
        return self.mode == "sampled"

    def desired(self, k0: int, k1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired motion ``(q_d, dq_d, ddq_d)`` at the grid points ``k0 .. k1 - 1``, each shape (k1 - k0, nv).

        The instants are ``k dt`` (the same doubles whatever the chunk), and the trajectories
        sample row by row, so any chunking gives the bits of one whole-run sample.
        """
        return self.trajectory.sample(np.arange(k0, k1) * self.dt)

    def desired_midpoints(self, k0: int, k1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired motion at the midpoints ``k dt + dt/2`` of the steps ``k0 .. k1 - 1``, each shape (k1 - k0, nv)."""
        return self.trajectory.sample(np.arange(k0, k1) * self.dt + 0.5 * self.dt)

    def desired_table(self, base: int, stop: int, midpoints: bool = True) -> np.ndarray:
        """The compiled loops' desired rows from grid point ``base`` to ``stop`` (inclusive).

        Row ``2 i`` is grid point ``base + i`` and row ``2 i + 1`` the midpoint of step
        ``base + i`` (zeros when ``midpoints`` is false), each row ``[q_d, dq_d, ddq_d]``;
        shape (2 (stop - base) + 1, 3 nv).
        """
        table = np.zeros((2 * (stop - base) + 1, 3 * self.nv))
        table[0::2] = np.hstack(self.desired(base, stop + 1))
        if midpoints and stop > base:
            table[1::2] = np.hstack(self.desired_midpoints(base, stop))
        return table

    @property
    def q_d(self) -> np.ndarray:
        """Desired positions at every grid point, shape (n_samples, nv).

        Memory in the duration: engines use :meth:`desired`.
        """
        return self.desired(0, self.n_samples)[0]

    @property
    def dq_d(self) -> np.ndarray:
        """Desired velocities at every grid point, shape (n_samples, nv) (as :attr:`q_d`)."""
        return self.desired(0, self.n_samples)[1]

    @property
    def ddq_d(self) -> np.ndarray:
        """Desired accelerations at every grid point, shape (n_samples, nv) (as :attr:`q_d`)."""
        return self.desired(0, self.n_samples)[2]

    @property
    def midpoints(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired motion at every step's midpoint, each shape (n_samples - 1, nv) (as :attr:`q_d`)."""
        return self.desired_midpoints(0, self.n_samples - 1)

    def initial_state(self) -> np.ndarray:
        r""":math:`x_0 = [q_0, \dot q_0, \xi_0]` (plant, then controller states)."""
        return np.concatenate([self.q0, self.dq0, self.controller.initial_state_at(self.q0, self.dq0)])


@dataclass(frozen=True)
class Plan:
    """How an engine would run a problem.

    Attributes:
        engine: The engine's name.
        name: The plan's name (e.g. ``"loop"``, ``"regressor"``, ``"body"``, ``"scalar"``).
        rank: Preference under ``engine="auto"``: the lowest rank among the usable plans wins.
        note: One line on what the plan does.
    """

    engine: str
    name: str
    rank: int
    note: str = ""


@dataclass(frozen=True)
class Divergence:
    """Where a loop stopped: step ``k`` whose update (or torque) left the finite / bounded set.

    Attributes:
        k: The step index.
        x: The state after the step (or at it, for a torque), shape (2 nv + n_states,).
        tau: The torque at the step, shape (nv,).
        bound: The bound that was checked, or ``None`` (finiteness only).
    """

    k: int
    x: np.ndarray
    tau: np.ndarray
    bound: float | None = None


@dataclass
class LoopOutcome:
    """What a loop logged.

    Attributes:
        states: ``[q, dq, controller states]`` per sample, shape (n_samples, 2 nv + n_states).
        torques: Torque the plant received per sample, shape (n_samples, nv).
        commands: Commanded torque per sample (realistic plants), or ``None`` (equal to ``torques``).
        divergence: Where the loop stopped, or ``None`` when it reached the end.
        info: What else the engine reports (e.g. ``step_timing`` of the step API).
    """

    states: np.ndarray
    torques: np.ndarray
    commands: np.ndarray | None = None
    divergence: Divergence | None = None
    info: dict = field(default_factory=dict)


class Engine(ABC):
    """One way of running a closed loop.

    Attributes:
        name: The name ``Simulation(..., engine=name)`` takes.
        description: One line for ``adaptrack engines``.
        releases_gil: Whether the loop runs without holding Python's GIL (one foreign call per
            chunk of steps), so that it can run beside other threads' work; a loop that calls
            Python per step holds it (and Pinocchio's bindings release and retake it on each
            call: two such loops on two threads are slower than one after the other).
        order: Where it is listed (``adaptrack engines``) and its place among plans of equal rank.
    """

    name: str = ""
    description: str = ""
    releases_gil: bool = False
    order: int = 100

    def unavailable(self) -> str | None:
        """Why this engine cannot run on this machine, or ``None`` when it can (cached; may load or build it)."""
        return None

    def listed_reason(self) -> str | None:
        """:meth:`unavailable` for listings (``adaptrack engines``): never loads or builds anything."""
        return self.unavailable()

    @abstractmethod
    def plan(self, problem: Problem) -> Plan | str:
        """The plan for ``problem``, or the reason (one line) this engine does not apply to it."""

    @abstractmethod
    def run(self, problem: Problem, plan: Plan, progress: Callable[[int, int], None] | None = None) -> LoopOutcome:
        """Integrate ``problem`` with ``plan`` (from :meth:`plan`); ``progress(done, total)`` now and then."""
