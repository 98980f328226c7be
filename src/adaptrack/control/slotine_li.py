r"""The Slotine–Li adaptive controller (Slotine & Li 1987; lesson, section 6).

.. math:: \tau = Y(q,\dot q,\dot q_r,\ddot q_r)\,\hat\theta - K_D s,\qquad
          \hat\theta = \theta_k + P\hat\phi,\qquad \dot{\hat\phi} = \text{law}(YP, s, \hat\phi)

With the gradient law :math:`\dot{\hat\phi} = -\Gamma (YP)^T s` this is exactly the lesson's
:math:`\dot{\hat\theta} = -\Gamma Y^T s` in the adapted coordinates.

Two paths compute the law's rate. The *fast path* (a law without internal states or context,
no robust modification, no saturation awareness — the lesson's case) calls
``law.rate_into(YP, s, φ̂, out)`` and is bit-identical to the lesson's programs. Otherwise the
controller fills a :class:`~adaptrack.control.laws.LawContext` (measured state, commanded and
applied torque, internal states) and calls ``law.rate_context_into(ctx, out)``, then applies the
:class:`~adaptrack.control.laws.Robust` modifications.

**Saturation awareness** (``torque_limits`` + ``saturation_aware=True``). The controller assumes
the plant clips the torque at ``±torque_limits`` (the URDF effort limits). Strategy *freeze*:

* on every joint whose commanded torque is at or beyond its limit, the tracking error fed to the
  law is zeroed, :math:`s_j \to 0` — the error there is caused by the missing torque, not by
  the parameters, and adapting on it winds the estimates up (the adaptive analogue of
  integrator anti-windup);
* laws that model the torque (composite) are fed the *applied* torque
  :math:`\operatorname{sat}(\tau)`, so their prediction error stays consistent.

Off saturation nothing changes, so the ideal-case Lyapunov argument holds whenever no joint
saturates.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pinocchio as pin

from adaptrack.control.base import Controller, ControllerDeclaration
from adaptrack.control.gains import Gains
from adaptrack.control.laws import AdaptationLaw, LawContext, Robust
from adaptrack.control.registry import ControllerEntry, ControllerRequest, register_controller
from adaptrack.errors import InvalidParameter
from adaptrack.model.parameters import Parameterization
from adaptrack.model.regressor import BodyRegressor, Dynamics

__all__ = ["SlotineLi"]


class SlotineLi(Controller):
    r"""Adaptive tracking controller with a linear-in-parameters model.

    Args:
        model: The controller's nominal Pinocchio model (structure of the regressor).
        parameterization: Which parameters are adapted and the known rest.
        law: Update law, e.g. :class:`~adaptrack.control.laws.Gradient`.
        gains: :math:`\Lambda`, :math:`K_D`.
        initial_estimates: :math:`\hat\phi(0)`, shape (p,).
        name: Label for reports.
        torque_limits: Joint torque limits [N m], shape (nv,) (e.g. ``model.effortLimit``), used
            when ``saturation_aware``.
        saturation_aware: Freeze the tracking-driven adaptation on saturated joints and feed the
            law the clipped torque (see the module notes).
        robust: Robust modifications of the law's rate, or ``None``.
    """

    form = "slotine_li"

    def __init__(
        self,
        model: pin.Model,
        parameterization: Parameterization,
        law: AdaptationLaw,
        gains: Gains,
        initial_estimates: np.ndarray,
        *,
        name: str = "slotine_li",
        torque_limits: np.ndarray | None = None,
        saturation_aware: bool = False,
        robust: Robust | None = None,
    ):
        super().__init__(gains)
        self.name = name
        # Regressor columns of the parameter space (optional Coulomb / armature blocks).
        self.dynamics = Dynamics.for_space(model, parameterization.space)
        self.parameterization = parameterization
        self.law = law
        phi0 = np.asarray(initial_estimates, dtype=float)
        if phi0.shape != (parameterization.size,):
            raise InvalidParameter(
                f"initial estimates: expected {parameterization.size} values, got shape {phi0.shape}"
            )
        if not np.all(np.isfinite(phi0)):
            raise InvalidParameter("initial estimates must be finite")
        self.initial_estimates = phi0
        self.n_states = parameterization.size + law.n_internal
        self._known = parameterization.known
        self._has_known = bool(np.any(self._known))
        # Hot-path buffers and the cheapest exact way to form Y P (see _adapted_regressor).
        nv, size = self.dynamics.nv, parameterization.size
        # Same memory layout as Parameterization.adapted_regressor's result (a column selection
        # is Fortran-ordered, a basis product C-ordered): BLAS sums in a layout-dependent order,
        # and the hot path must reproduce it bit for bit.
        order: Literal["F", "C"] = "F" if parameterization.columns is not None else "C"
        self._adapted = np.empty((nv, size), order=order)
        self._known_tau = np.empty(nv)
        # General path (laws with context or internal states, robust, saturation awareness).
        if saturation_aware:
            if torque_limits is None:
                raise InvalidParameter("saturation_aware needs torque_limits")
        if torque_limits is not None:
            torque_limits = np.asarray(torque_limits, dtype=float)
            if torque_limits.shape != (nv,) or np.any(~(torque_limits > 0)):
                raise InvalidParameter(f"torque_limits: expected {nv} positive values, got {torque_limits}")
        self.torque_limits = torque_limits
        self.saturation_aware = bool(saturation_aware)
        self.robust = robust if robust is not None and robust.active else None
        if self.robust is not None:
            self.robust.center = phi0.copy()
            self.robust.check_initial(phi0, parameterization.names)
        check = getattr(law, "check_initial", None)
        if check is not None:
            check(phi0)
        self._fast = not (law.needs_context or law.n_internal or self.robust is not None or self.saturation_aware)
        # Payload-only (whole bodies adapted, gradient-type law): the cheaper exact kernels.
        self._bodies = BodyRegressor.for_parameterization(model, parameterization) if self._fast else None
        self._ctx = LawContext(s=np.empty(nv), tau_applied=np.empty(nv), saturated=np.zeros(nv, dtype=bool))

    @property
    def declaration(self) -> ControllerDeclaration:
        """Slotine–Li with its law's declaration and the active modifications."""
        modifications = tuple(
            sorted(
                name
                for name, on in (("robust", self.robust is not None), ("saturation_aware", self.saturation_aware))
                if on
            )
        )
        settings: dict = {}
        if self.robust is not None:
            robust = self.robust
            assert robust.center is not None  # set to the initial estimates at construction
            settings.update(
                sigma=float(robust.sigma),
                deadzone=float(robust.deadzone),
                center=robust.center.copy(),
                lower=None if robust.lower is None else robust.lower.copy(),
                upper=None if robust.upper is None else robust.upper.copy(),
                physical_floor=robust.physical_floor,
            )
        if self.saturation_aware:
            assert self.torque_limits is not None  # required with saturation_aware (__init__)
            settings["torque_limits"] = self.torque_limits.copy()
        return ControllerDeclaration(self.form, self.n_states, self.law.declaration, modifications, settings)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.parameterization.names

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.initial_estimates, self.law.initial_internal()])

    def initial_state_at(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The estimates and the law's states for a start at ``q``, ``dq`` (the law's filters consistent with it)."""
        return np.concatenate([self.initial_estimates, self.law.initial_internal_at(q, dq)])

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        tau = np.empty(self.dynamics.nv)
        rate = np.empty(self.n_states)
        SlotineLi.evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau, rate)  # not a subclass override
        return tau, rate

    def evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau_out, rate_out):
        r""":math:`\tau = Y P\hat\phi + Y\theta_k - K_D s` and the law's rate, in place."""
        err = self.errors_into(q, dq, q_d, dq_d, ddq_d)
        phi_hat = state[: self.parameterization.size]
        if self._bodies is not None:  # payload-only fast path (same values to rounding)
            regressor, known_tau = self._bodies.evaluate(q, dq, err.dq_r, err.ddq_r)
            np.matmul(regressor, phi_hat, out=tau_out)
            tau_out += known_tau
            tau_out -= np.matmul(self.gains.K_D, err.s, out=self._kd_s)
            self.law.rate_into(regressor, err.s, phi_hat, rate_out)
            return
        regressor_full = self.dynamics.slotine_li_regressor(q, dq, err.dq_r, err.ddq_r)
        regressor = self._adapted_regressor(regressor_full)
        np.matmul(regressor, phi_hat, out=tau_out)
        if self._has_known:
            tau_out += np.matmul(regressor_full, self._known, out=self._known_tau)
        tau_out -= np.matmul(self.gains.K_D, err.s, out=self._kd_s)
        if self._fast:
            self.law.rate_into(regressor, err.s, phi_hat, rate_out)
            return
        self._general_rate(q, dq, err.s, regressor, regressor_full, tau_out, state, rate_out)

    def _general_rate(self, q, dq, s, regressor, regressor_full, tau, state, rate_out):
        """Fill the law context, call the law, apply the robust modifications."""
        p = self.parameterization.size
        ctx = self._ctx
        ctx.q, ctx.dq, ctx.s_raw = q, dq, s
        ctx.regressor, ctx.regressor_full, ctx.tau = regressor, regressor_full, tau
        ctx.phi_hat, ctx.internal = state[:p], state[p:]
        if self.robust is not None:
            self.robust.filter_s(s, ctx.s)
        else:
            ctx.s[...] = s
        if self.saturation_aware:
            limits = self.torque_limits
            np.greater_equal(np.abs(tau), limits, out=ctx.saturated)
            ctx.s[ctx.saturated] = 0.0
            np.clip(tau, -limits, limits, out=ctx.tau_applied)
        else:
            ctx.tau_applied[...] = tau
        self.law.rate_context_into(ctx, rate_out)
        if self.robust is not None:
            self.robust.modify(self.law, ctx, rate_out[:p])

    def _adapted_regressor(self, regressor_full: np.ndarray) -> np.ndarray:
        """:meth:`Parameterization.adapted_regressor` into a reused buffer (same values, same layout)."""
        param = self.parameterization
        if param.columns is not None:
            return np.take(regressor_full, param.columns, axis=1, out=self._adapted, mode="clip")
        return np.matmul(regressor_full, param.basis, out=self._adapted)

    def full_estimates(self, phi_hat: np.ndarray) -> np.ndarray:
        """The full parameter vector implied by the adapted estimates."""
        return self.parameterization.to_full(phi_hat)


def _build(request: ControllerRequest) -> SlotineLi:
    """The scenario's adaptive controller on the model it believes at t = 0 (its adaptation resolved)."""
    parts = request.adaptive
    if parts is None:
        raise InvalidParameter("slotine_li needs its adaptation: parameterization, law and initial estimates")
    return SlotineLi(
        request.models[0],  # the model at t = 0 gives the initial estimates and the known part
        parts.parameterization,
        parts.law,
        request.gains,
        parts.initial_estimates,
        torque_limits=parts.torque_limits,
        saturation_aware=parts.saturation_aware,
        robust=parts.robust,
        name=request.label,
    )


register_controller(
    ControllerEntry(
        "slotine_li",
        _build,
        builds=SlotineLi,
        baseline=False,
        adapts=True,
        order=0,
        summary="Slotine-Li adaptive control: tau = Y theta_hat - K_D s, theta_hat by the adaptation law",
    )
)
