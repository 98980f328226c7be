r"""Interface of a parameter update law :math:`\dot{\hat\phi} = f(Y, s, \hat\phi, \dots)`.

Two call paths:

* :meth:`AdaptationLaw.rate_into` ``(Y P, s, φ̂, out)``: the gradient law's hot path, used by
  :class:`~adaptrack.control.SlotineLi` when nothing else is needed (no internal states,
  no robust modification, no saturation awareness); it is bit-identical to the lesson.
* :meth:`AdaptationLaw.rate_context_into` ``(ctx, out)``: the general path. ``ctx`` is a
  :class:`LawContext` filled by the controller with the measured state, the applied torque and
  the law's internal states; ``out`` is the whole controller-state rate
  ``[dφ̂/dt, d(internal)/dt]``. Laws with internal states (composite: filters and gain matrix)
  or that need more than ``Y P`` and ``s`` (physically consistent) override it.

A law's internal states are appended after φ̂ in the controller state and integrated jointly
with the plant by the simulation's RK4.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

__all__ = ["AdaptationLaw", "LawContext", "LawDeclaration"]


@dataclass
class LawContext:
    r"""What an update law may use at one evaluation (filled in place by the controller).

    Attributes:
        q, dq: Measured joint positions and velocities, shape (nv,).
        s: Filtered error as the law should use it (after dead-zone / saturation masking),
            shape (nv,).
        s_raw: The unmodified filtered error, shape (nv,).
        regressor: Adapted Slotine–Li regressor :math:`Y P`, shape (nv, p).
        regressor_full: Full Slotine–Li regressor :math:`Y`, shape (nv, n_theta).
        tau: Torque commanded by the controller, shape (nv,).
        tau_applied: Torque the plant receives as far as the controller knows (``tau`` clipped
            at the torque limits when the controller is saturation aware), shape (nv,).
        saturated: Joints at their torque limit, bool shape (nv,) (all False if unaware).
        phi_hat: Current estimates, shape (p,).
        internal: The law's internal states, shape (n_internal,).

    """

    q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dq: np.ndarray = field(default_factory=lambda: np.zeros(0))
    s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    s_raw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    regressor: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    regressor_full: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    tau: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tau_applied: np.ndarray = field(default_factory=lambda: np.zeros(0))
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    phi_hat: np.ndarray = field(default_factory=lambda: np.zeros(0))
    internal: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class LawDeclaration:
    r"""What an update law is, as plain data (engines read this, never the law's internals).

    Attributes:
        name: The law's name (as in scenario files).
        form: The equations: ``"gradient"`` for :math:`\dot{\hat\phi} = -\Gamma (YP)^T s`
            exactly; ``"custom"`` for anything else (a law defined elsewhere, a subclass that
            redefines the rate) — it runs on the reference engine.
        time: ``"continuous"``: a rate integrated with the loop.
        internal_states: Size of the law's own states (appended after the estimates).
        needs_context: Whether the law reads more than ``Y P`` and ``s`` (a :class:`LawContext`).
        gain: The constant adaptation gain :math:`\Gamma`, shape (p, p), for a gradient-form law;
            ``None`` otherwise.
        constants: The law's other constants by name, as plain data (e.g. the physically
            consistent law's ``body_index``, per-body ``gamma``, ``viscous_index``,
            ``viscous_gamma``, ``viscous_rule``); empty when the gain says it all.
    """

    name: str
    form: str = "custom"
    time: str = "continuous"
    internal_states: int = 0
    needs_context: bool = False
    gain: np.ndarray | None = None
    constants: dict = field(default_factory=dict)


class AdaptationLaw(ABC):
    """An update law for the adapted parameters.

    A law may carry its own internal states (e.g. a time-varying gain); ``n_internal`` says how
    many, and they are integrated with the rest of the closed loop. The gradient law has none.

    Attributes:
        name: Short name used in scenario files and reports.
        n_internal: Size of the law's internal state (appended after the parameter estimates).
        needs_context: Whether the law must be called through :meth:`rate_context_into`.
        robust: Robust modifications (:class:`~adaptrack.control.laws.Robust`) applied by the
            controller after the law's rate, or ``None``.

    """

    name: str = ""
    n_internal: int = 0
    needs_context: bool = False
    robust = None
    #: The equations this class implements (see :class:`LawDeclaration`); a subclass that
    #: redefines the rate without saying what it is becomes ``"custom"``.
    form: str = "custom"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "form" not in cls.__dict__ and any(m in cls.__dict__ for m in ("rate", "rate_into", "rate_context_into")):
            cls.form = "custom"
        # A subclass that redefines only ``rate`` (e.g. a teaching variant of Gradient) must not
        # be bypassed by an inherited, faster ``rate_into``.
        if "rate" in cls.__dict__ and "rate_into" not in cls.__dict__:
            cls.rate_into = AdaptationLaw.rate_into

    @property
    def declaration(self) -> LawDeclaration:
        """What this law is (:class:`LawDeclaration`)."""
        return LawDeclaration(self.name, self.form, "continuous", self.n_internal, self.needs_context, None)

    def lyapunov_along(self, phi_error: np.ndarray, internal: np.ndarray, phi_hat: np.ndarray) -> np.ndarray:
        """:meth:`lyapunov` along a run, passing the internal states only to laws that take them.

        Laws written against the one-argument form ``lyapunov(phi_error)`` keep working.
        """
        if len(inspect.signature(self.lyapunov).parameters) >= 3:
            return self.lyapunov(phi_error, internal, phi_hat)
        return self.lyapunov(phi_error)

    @abstractmethod
    def rate(self, regressor: np.ndarray, s: np.ndarray, phi_hat: np.ndarray) -> np.ndarray:
        r""":math:`\dot{\hat\phi}`, shape (p,).

        Args:
            regressor: Adapted regressor :math:`Y P`, shape (nv, p).
            s: Filtered tracking error, shape (nv,).
            phi_hat: Current estimates, shape (p,).

        """

    def rate_into(self, regressor: np.ndarray, s: np.ndarray, phi_hat: np.ndarray, out: np.ndarray) -> None:
        """:meth:`rate` into ``out`` (the simulation's hot path); override to avoid copies."""
        out[:] = self.rate(regressor, s, phi_hat)

    def rate_context_into(self, ctx: LawContext, out: np.ndarray) -> None:
        """The general path: the whole rate ``[dφ̂/dt, d(internal)/dt]`` into ``out``.

        The default calls :meth:`rate_into` (laws without internal states).
        """
        p = ctx.phi_hat.size
        self.rate_into(ctx.regressor, ctx.s, ctx.phi_hat, out[:p])

    def initial_internal(self) -> np.ndarray:
        """Initial internal states, shape (n_internal,)."""
        return np.zeros(self.n_internal)

    def initial_internal_at(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Initial internal states for a run starting at ``q`` [rad], ``dq`` [rad/s], shape (n_internal,).

        Default: :meth:`initial_internal` (laws whose filters depend on the start override it).
        """
        return self.initial_internal()

    def gain_times(self, ctx: LawContext, vector: np.ndarray) -> np.ndarray:
        r"""Apply the law's current adaptation gain to ``vector``.

        :math:`\Gamma v`, :math:`P(t)v` or :math:`\gamma\,(\nabla^2\psi)^{-1}v`; used by the
        σ-modification and the projection.
        """
        raise NotImplementedError

    @abstractmethod
    def lyapunov(
        self,
        phi_error: np.ndarray,
        internal: np.ndarray | None = None,
        phi_hat: np.ndarray | None = None,
    ) -> np.ndarray:
        r"""The law's parameter term of the Lyapunov function, per sample.

        Args:
            phi_error: :math:`\tilde\phi = \hat\phi - \phi`, shape (N, p).
            internal: The law's internal states per sample, shape (N, n_internal) (e.g. the
                composite law's :math:`P(t)`); may be omitted by laws without internal states.
            phi_hat: :math:`\hat\phi` per sample, shape (N, p) (the Bregman divergence of the
                physically consistent law needs the estimate itself, not only the error).

        Returns:
            Shape (N,).

        """
