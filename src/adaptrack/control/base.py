r"""The controller interface and the filtered tracking error of the lesson.

.. math:: e = q - q_d,\quad \dot q_r = \dot q_d - \Lambda e,\quad
          \ddot q_r = \ddot q_d - \Lambda\dot e,\quad s = \dot q - \dot q_r = \dot e + \Lambda e
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from adaptrack.control.gains import Gains
from adaptrack.control.laws.base import LawDeclaration

if TYPE_CHECKING:
    from adaptrack.model.model_choice import ModelChoice

__all__ = ["Controller", "ControllerDeclaration", "TrackingErrors"]


@dataclass
class TrackingErrors:
    r"""Errors and reference motion at one instant (lesson, section 3).

    Attributes:
        e: Position error :math:`q - q_d`, shape (nv,).
        de: Velocity error :math:`\dot q - \dot q_d`, shape (nv,).
        s: Filtered error :math:`\dot e + \Lambda e`, shape (nv,).
        dq_r: Reference velocity :math:`\dot q_d - \Lambda e`, shape (nv,).
        ddq_r: Reference acceleration :math:`\ddot q_d - \Lambda\dot e`, shape (nv,).
    """

    e: np.ndarray
    de: np.ndarray
    s: np.ndarray
    dq_r: np.ndarray
    ddq_r: np.ndarray


@dataclass(frozen=True)
class ControllerDeclaration:
    """What a controller is, as plain data: engines decide from this whether they can run it.

    Attributes:
        form: The equations: ``"slotine_li"``, ``"computed_torque"``, ``"pd_gravity"``, or
            ``"custom"`` (a controller defined elsewhere, or a subclass that redefines the
            update: it runs on the reference engine).
        n_states: Size of the internal state integrated with the loop.
        law: The update law's declaration (adaptive controllers), else ``None``.
        modifications: What changes the law's input or output (``"robust"``,
            ``"saturation_aware"``), sorted; empty for the plain law.
        settings: The modifications' constants by name, as plain data: ``sigma`` [1/s],
            ``deadzone`` [rad/s], ``center`` (φ₀, shape (p,)), ``lower`` / ``upper`` (shape (p,)
            or ``None``), ``physical_floor`` (or ``None``) for ``"robust"``; ``torque_limits``
            [N m] (shape (nv,)) for ``"saturation_aware"``. Empty for the plain law.
    """

    form: str
    n_states: int = 0
    law: LawDeclaration | None = None
    modifications: tuple[str, ...] = ()
    settings: dict = field(default_factory=dict)


class Controller(ABC):
    """A joint-torque controller, possibly with internal (adaptive) states.

    Subclasses implement :meth:`evaluate` (their equations, on NumPy) and say what they are
    (:attr:`form`, :attr:`declaration`); the engines (:mod:`adaptrack.engines`) integrate the
    returned state rate jointly with the plant (the lesson's continuous mode), on the
    reference loop or on an accelerated one that accepts the declaration.

    Attributes:
        name: Label used in reports and file names.
        gains: The tracking gains.
        n_states: Size of the controller's internal state (0 for fixed controllers).
    """

    name: str = "controller"
    n_states: int = 0
    #: The equations this class implements (see :class:`ControllerDeclaration`); a subclass that
    #: redefines the update without saying what it is becomes ``"custom"``.
    form: str = "custom"
    #: The model it believes, when a scenario built it (set there; no class default: read with getattr).
    model_choice: ModelChoice

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "form" not in cls.__dict__ and ("evaluate" in cls.__dict__ or "evaluate_into" in cls.__dict__):
            cls.form = "custom"
        # A subclass that redefines only ``evaluate`` must not be bypassed by an inherited
        # buffer-filling ``evaluate_into`` (the simulation calls the latter).
        if "evaluate" in cls.__dict__ and "evaluate_into" not in cls.__dict__:
            cls.evaluate_into = Controller.evaluate_into

    def __init__(self, gains: Gains):
        self.gains = gains
        self._diagonal_lambda = np.count_nonzero(gains.Lambda - np.diag(np.diag(gains.Lambda))) == 0
        self._lambda_diag = np.diag(gains.Lambda).copy()
        # Work buffers of the in-place hot path (errors_into, evaluate_into).
        nv = self._lambda_diag.size
        self._err = TrackingErrors(*(np.empty(nv) for _ in range(5)))
        self._lam_e = np.empty(nv)
        self._lam_de = np.empty(nv)
        self._kd_s = np.empty(nv)

    @property
    def declaration(self) -> ControllerDeclaration:
        """What this controller is (:class:`ControllerDeclaration`); never how it is run."""
        return ControllerDeclaration(self.form, self.n_states)

    def initial_state(self) -> np.ndarray:
        """Initial internal state, shape (n_states,)."""
        return np.zeros(0)

    def initial_state_at(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Initial internal state of a run starting at ``q`` [rad], ``dq`` [rad/s], shape (n_states,).

        Default: :meth:`initial_state` (a start-dependent filter overrides it: the composite law).
        """
        return self.initial_state()

    def errors(self, q, dq, q_d, dq_d, ddq_d) -> TrackingErrors:
        """The lesson's filtered error and reference motion."""
        e = q - q_d
        de = dq - dq_d
        if self._diagonal_lambda:
            lam_e = self._lambda_diag * e
            lam_de = self._lambda_diag * de
        else:
            lam_e = self.gains.Lambda @ e
            lam_de = self.gains.Lambda @ de
        return TrackingErrors(e, de, de + lam_e, dq_d - lam_e, ddq_d - lam_de)

    def errors_into(self, q, dq, q_d, dq_d, ddq_d) -> TrackingErrors:
        """:meth:`errors` computed into the controller's own buffers (same operations, same bits).

        The returned object and its arrays are reused by the next call.
        """
        err, lam_e, lam_de = self._err, self._lam_e, self._lam_de
        np.subtract(q, q_d, out=err.e)
        np.subtract(dq, dq_d, out=err.de)
        if self._diagonal_lambda:
            np.multiply(self._lambda_diag, err.e, out=lam_e)
            np.multiply(self._lambda_diag, err.de, out=lam_de)
        else:
            np.matmul(self.gains.Lambda, err.e, out=lam_e)
            np.matmul(self.gains.Lambda, err.de, out=lam_de)
        np.add(err.de, lam_e, out=err.s)
        np.subtract(dq_d, lam_e, out=err.dq_r)
        np.subtract(ddq_d, lam_de, out=err.ddq_r)
        return err

    def filtered_error(self, e: np.ndarray, de: np.ndarray) -> np.ndarray:
        r""":math:`s = \dot e + \Lambda e` for stacked samples, shapes (N, nv)."""
        return de + e @ self.gains.Lambda.T

    @abstractmethod
    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state) -> tuple[np.ndarray, np.ndarray]:
        """Joint torque [N m] and internal-state rate.

        Args:
            q, dq: Measured joint positions [rad] and velocities [rad/s], shape (nv,).
            q_d, dq_d, ddq_d: Desired motion, shape (nv,).
            state: Internal state, shape (n_states,).

        Returns:
            ``(tau, state_rate)`` of shapes (nv,) and (n_states,).
        """

    def evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau_out, rate_out) -> None:
        """:meth:`evaluate` writing into ``tau_out`` (nv,) and ``rate_out`` (n_states,).

        The simulation's hot path calls this; the built-in controllers override it to work in
        their own buffers, with exactly the operations of :meth:`evaluate`.
        """
        tau, rate = self.evaluate(q, dq, q_d, dq_d, ddq_d, state)
        tau_out[:] = tau
        rate_out[:] = rate

    def stepper(self, trajectory, control_rate: float, *, adaptation_integrator: str = "euler", timing: bool = True):
        """This controller one sample at a time (:class:`~adaptrack.control.step.StepController`).

        Args:
            trajectory: Desired motion.
            control_rate: Sample rate f_c [Hz].
            adaptation_integrator: ``"euler"`` or ``"rk4"`` over the sample period.
            timing: Record the time of every :meth:`StepController.step` call.

        Returns:
            A :class:`~adaptrack.control.step.StepController`: ``tau = ctrl.step(t, q, dq)``.
        """
        from adaptrack.control.step import StepController

        return StepController(
            self, trajectory, control_rate, adaptation_integrator=adaptation_integrator, timing=timing
        )

    # -- the controller's model, possibly one per plant payload phase --------------------------

    def _set_models(self, model) -> None:
        """Keep one :class:`~adaptrack.model.regressor.Dynamics` per model; ``self.dynamics`` is the current one."""
        from adaptrack.model.regressor import Dynamics

        models = tuple(model) if isinstance(model, Sequence) else (model,)
        if not models:
            raise ValueError("a controller needs at least one model")
        self._phase_dynamics = tuple(Dynamics(m) for m in models)
        self.dynamics = self._phase_dynamics[0]

    @property
    def phase_scheduled(self) -> bool:
        """Whether the model changes with the plant's payload phase (``model: true``)."""
        return len(getattr(self, "_phase_dynamics", ())) > 1

    def enter_phase(self, index: int) -> None:
        """Called by the engines when the plant enters payload phase ``index`` (0 at the start).

        A controller on the true model (one model per phase) switches to that phase's model;
        every other controller ignores it.
        """
        dynamics = getattr(self, "_phase_dynamics", ())
        if len(dynamics) > 1:
            self.dynamics = dynamics[min(index, len(dynamics) - 1)]

    # Adaptive controllers override these.
    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the adapted parameters (empty for fixed controllers)."""
        return ()
