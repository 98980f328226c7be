r"""Composite adaptation (Slotine & Li 1989): tracking error plus filtered-torque prediction error.

The torque model that needs no acceleration is the generalized-momentum form
(:mod:`~adaptrack.control.laws.momentum`): with :math:`p = M\dot q = Y_p\theta`,

.. math:: \tau = \dot p + Y_b\theta,\qquad Y_b\theta = -C^T\dot q + g + B\dot q .

Filtering by :math:`H(s) = \lambda_f/(s+\lambda_f)` (``x_f`` below) and using
:math:`H[\dot p] = \lambda_f(p - H[p])`:

.. math:: \tau_f = W\theta,\qquad W = \lambda_f\,(Y_p - Y_{p,f}) + Y_{b,f}.

In the adapted coordinates :math:`\theta = \theta_k + P_\phi\phi` the prediction error is
:math:`\varepsilon = W P_\phi\hat\phi + W\theta_k - \tau_f = W P_\phi\tilde\phi` (the truth
being representable). The law, with the time-varying gain :math:`P(t)` (a least-squares
gain with bounded-gain forgetting) is

.. math:: \dot{\hat\phi} = -P\,\big(Y^T s + W^T R\,\varepsilon\big),\qquad
          \dot P = \lambda(t)\,P - P\,W^T R W\,P,\qquad
          \lambda(t) = \lambda_0\,\big(1 - \|P\|_F/k_0\big)_+ ,\qquad P(0) = \Gamma .

(:math:`Y` and :math:`W` here mean the adapted :math:`YP_\phi` and :math:`WP_\phi`.) With
:math:`V = \tfrac12 s^TMs + \tfrac12\tilde\phi^TP^{-1}\tilde\phi` and
:math:`\dot{(P^{-1})} = -\lambda P^{-1} + W^TRW`:

.. math:: \dot V = -s^TK_Ds - \tfrac12\,\varepsilon^T R\,\varepsilon
          - \tfrac{\lambda}{2}\,\tilde\phi^T P^{-1}\tilde\phi \;\le 0 .

Since :math:`\|P\|_2 \le \|P\|_F` and :math:`\lambda \ge 0` only while :math:`\|P\|_F < k_0`,
the gain stays bounded by :math:`k_0` (Slotine & Li's bounded-gain forgetting); with
:math:`\lambda_0 = 0` it is pure least squares (the gain only shrinks).

Internal states (appended after :math:`\hat\phi`, integrated by the simulation's RK4):
:math:`[Y_{p,f}\bar P,\ Y_{b,f}\bar P,\ \tau_f,\ P]` with :math:`\bar P = [P_\phi\ |\ \theta_k]`
(the known part's filtered torque rides along as one extra column), zero at t = 0 except
:math:`P(0) = \Gamma` and, for a start in motion, :math:`Y_{p,f}(0) = Y_p(q_0, \dot q_0)\bar P`
(:meth:`Composite.initial_internal_at`): then :math:`\tau_f = W\theta` holds exactly from t = 0.

The filter's torque input is the torque the plant *receives*: the commanded torque, or its
clipped value when the controller is saturation aware (:class:`~adaptrack.control.SlotineLi`
``torque_limits``).
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field, field_validator, model_validator

from adaptrack.control.gains import as_spd
from adaptrack.control.laws.base import AdaptationLaw, LawContext, LawDeclaration
from adaptrack.control.laws.momentum import MomentumRegressors
from adaptrack.control.laws.registry import LawEntry, LawOptionError, LawRequest, register_law
from adaptrack.errors import InvalidParameter
from adaptrack.schema_types import Real, Strict, finite

__all__ = ["Composite", "CompositeSpec"]


class Composite(AdaptationLaw):
    r"""Composite adaptation with a least-squares gain and bounded-gain forgetting.

    Args:
        model: The controller's nominal Pinocchio model (structure of the regressors).
        parameterization: The controller's :class:`~adaptrack.model.parameters.Parameterization`.
        gamma: :math:`P(0) = \Gamma`, SPD: scalar, diagonal (p,) or (p, p).
        filter_bandwidth: :math:`\lambda_f` [rad/s] of the torque / regressor filter, > 0.
        weight: :math:`R`, weight of the prediction error: scalar or one value per joint (> 0),
            units 1/(N m)² per unit of :math:`\dot\phi`-gain.
        forgetting: :math:`\lambda_0` [1/s], >= 0 (0: pure least squares).
        gain_bound: :math:`k_0`, bound on :math:`\|P\|_F`; required when ``forgetting > 0`` and
            at least :math:`\|\Gamma\|_F`.

    """

    name = "composite"
    form = "composite"
    needs_context = True

    def __init__(
        self,
        model,
        parameterization,
        gamma,
        *,
        filter_bandwidth: float,
        weight=1.0,
        forgetting: float = 0.0,
        gain_bound: float | None = None,
    ):
        p = parameterization.size
        self.size = p
        self.gamma = as_spd("Gamma", gamma, p)
        if not (np.isfinite(filter_bandwidth) and filter_bandwidth > 0):
            raise InvalidParameter(f"filter_bandwidth must be > 0 rad/s, got {filter_bandwidth}")
        self.filter_bandwidth = float(filter_bandwidth)
        self.momentum = MomentumRegressors(model)
        nv = self.momentum.nv
        self.nv = nv
        weight = np.asarray(weight, dtype=float)
        if weight.ndim == 0:
            weight = np.full(nv, float(weight))
        if weight.shape != (nv,) or not np.all(np.isfinite(weight)) or np.any(weight <= 0):
            raise InvalidParameter(f"weight must be > 0, a scalar or one value per joint ({nv})")
        self.weight = weight
        if not (np.isfinite(forgetting) and forgetting >= 0):
            raise InvalidParameter(f"forgetting must be >= 0 1/s, got {forgetting}")
        self.forgetting = float(forgetting)
        if self.forgetting > 0:
            if gain_bound is None:
                raise InvalidParameter("forgetting > 0 needs gain_bound (k0, the bound on ||P||_F)")
            if not gain_bound >= np.linalg.norm(self.gamma):
                raise InvalidParameter(
                    f"gain_bound ({gain_bound:g}) must be at least ||Gamma||_F = {np.linalg.norm(self.gamma):.6g}"
                )
        self.gain_bound = None if gain_bound is None else float(gain_bound)
        self.parameterization = parameterization
        self._basis_aug = np.hstack([parameterization.basis, parameterization.known[:, None]])
        n_in = self.momentum.n_bodies * 10
        self._n_inertial = n_in
        n_theta = parameterization.space.size
        self._Yp_full = np.zeros((nv, n_theta))
        self._Yb_full = np.zeros((nv, n_theta))
        self._visc_diag = self._Yb_full.reshape(-1)[n_in :: n_theta + 1][:nv] if n_theta > n_in else None
        m = nv * (p + 1)
        self._slices = (
            slice(0, m),
            slice(m, 2 * m),
            slice(2 * m, 2 * m + nv),
            slice(2 * m + nv, 2 * m + nv + p * p),
        )
        self.n_internal = 2 * m + nv + p * p

    @property
    def declaration(self) -> LawDeclaration:
        """The composite law with its constants (copies): λ_f, R, λ₀, k₀, and −g of its momentum regressors [m/s²]."""
        constants = {
            "filter_bandwidth": self.filter_bandwidth,
            "weight": self.weight.copy(),
            "forgetting": self.forgetting,
            "gain_bound": self.gain_bound,
            "gravity": self.momentum.gravity_motion[:3].copy(),
        }
        return LawDeclaration(self.name, self.form, "continuous", self.n_internal, self.needs_context, None, constants)

    # -- state layout -------------------------------------------------------------------------

    def initial_internal(self) -> np.ndarray:
        x = np.zeros(self.n_internal)
        x[self._slices[3]] = self.gamma.reshape(-1)
        return x

    def initial_internal_at(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        r"""The filters started consistent with a start at ``q``, ``dq``: :math:`Y_{p,f}(0) = Y_p(q_0, \dot q_0)\bar P`.

        Then :math:`W(0) = 0 = \tau_f(0)`, so :math:`\tau_f = W\theta` holds from t = 0 (its error
        obeys :math:`\dot\delta = -\lambda_f\delta`) and :math:`\varepsilon = WP_\phi\tilde\phi`
        exactly: no prediction-error transient for a start in motion. At rest it is
        :meth:`initial_internal` (zeros).
        """
        x = self.initial_internal()
        dq = np.asarray(dq, dtype=float)
        if np.any(dq != 0.0):
            Yp_aug, _ = self._instant(np.asarray(q, dtype=float), dq)
            x[self._slices[0]] = Yp_aug.reshape(-1)
        return x

    def gain_matrix(self, internal: np.ndarray) -> np.ndarray:
        """:math:`P` from one internal-state vector (symmetrized), shape (p, p)."""
        P = internal[self._slices[3]].reshape(self.size, self.size)
        return 0.5 * (P + P.T)

    def split(self, internal: np.ndarray):
        """``(Y_pf, Y_bf, tau_f, P)`` views of one internal-state vector."""
        p, nv = self.size, self.nv
        a, b, c, d = self._slices
        return (
            internal[a].reshape(nv, p + 1),
            internal[b].reshape(nv, p + 1),
            internal[c],
            internal[d].reshape(p, p),
        )

    # -- rates ----------------------------------------------------------------------------------

    def regression_matrix(self, ctx: LawContext):
        r"""``(W, w_k, eps)``: :math:`WP_\phi`, :math:`W\theta_k` and the prediction error."""
        Ypf, Ybf, tauf, _ = self.split(ctx.internal)
        Yp_aug, Yb_aug = self._instant(ctx.q, ctx.dq)
        W_aug = self.filter_bandwidth * (Yp_aug - Ypf) + Ybf
        W = W_aug[:, : self.size]
        eps = W @ ctx.phi_hat + W_aug[:, self.size] - tauf
        return W, W_aug[:, self.size], eps, Yp_aug, Yb_aug

    def _instant(self, q, dq):
        Yp, Yct, Yg = self.momentum.compute(q, dq)
        n_in = self._n_inertial
        self._Yp_full[:, :n_in] = Yp
        np.subtract(Yg, Yct, out=self._Yb_full[:, :n_in])
        if self._visc_diag is not None:
            self._visc_diag[...] = dq
        return self._Yp_full @ self._basis_aug, self._Yb_full @ self._basis_aug

    def rate_context_into(self, ctx: LawContext, out: np.ndarray) -> None:
        p = self.size
        lf = self.filter_bandwidth
        Ypf, Ybf, tauf, Pstate = self.split(ctx.internal)
        W, _, eps, Yp_aug, Yb_aug = self.regression_matrix(ctx)
        P = 0.5 * (Pstate + Pstate.T)
        g = ctx.regressor.T @ ctx.s + W.T @ (self.weight * eps)
        out[:p] = -(P @ g)
        d_Ypf, d_Ybf, d_tauf, d_P = self.split(out[p:])
        np.multiply(lf, Yp_aug - Ypf, out=d_Ypf)
        np.multiply(lf, Yb_aug - Ybf, out=d_Ybf)
        np.multiply(lf, ctx.tau_applied - tauf, out=d_tauf)
        PW = P @ W.T  # (p, nv)
        dP = -(PW * self.weight) @ PW.T
        if self.forgetting > 0:
            lam = self.forgetting * max(0.0, 1.0 - np.linalg.norm(P) / self.gain_bound)
            dP += lam * P
        d_P[...] = dP

    def rate(self, regressor, s, phi_hat):
        raise InvalidParameter("the composite law needs the controller's context (rate_context_into)")

    def gain_times(self, ctx, vector):
        return self.gain_matrix(ctx.internal) @ vector

    def lyapunov(self, phi_error, internal=None, phi_hat=None):
        r""":math:`\tfrac12\tilde\phi^TP(t)^{-1}\tilde\phi` per sample (P(t) from ``internal``)."""
        phi_error = np.atleast_2d(phi_error)
        if internal is None:
            raise InvalidParameter("the composite law's Lyapunov function needs P(t) (internal states)")
        internal = np.atleast_2d(internal)
        p = self.size
        out = np.empty(phi_error.shape[0])
        chunk = 2048
        for start in range(0, phi_error.shape[0], chunk):
            P = internal[start : start + chunk, self._slices[3]].reshape(-1, p, p)
            P = 0.5 * (P + np.swapaxes(P, 1, 2))
            e = phi_error[start : start + chunk]
            out[start : start + chunk] = 0.5 * np.einsum("ni,ni->n", e, np.linalg.solve(P, e[..., None])[..., 0])
        return out


class CompositeSpec(Strict):
    """``adaptation.composite``: options of the composite law (Slotine & Li 1989)."""

    filter_bandwidth: Annotated[Real, Field(gt=0, description="lambda_f [rad/s] of the torque filter")] = 10.0
    weight: Annotated[Real, Field(gt=0)] | list[Annotated[Real, Field(gt=0)]] = Field(
        1.0, description="R: prediction-error weight, scalar or one per joint"
    )
    forgetting: Annotated[Real, Field(ge=0, description="lambda_0 [1/s]; 0: pure least squares")] = 0.0
    gain_bound: Annotated[Real, Field(gt=0, description="k0: bound on ||P||_F (needed with forgetting)")] | None = None

    _check_finite = field_validator("filter_bandwidth", "weight", "forgetting", "gain_bound", mode="before")(finite)

    @model_validator(mode="after")
    def _bound_with_forgetting(self) -> CompositeSpec:
        if self.forgetting > 0 and self.gain_bound is None:
            raise ValueError("'forgetting' > 0 needs 'gain_bound' (k0, the bound on ||P||_F)")
        return self


def _build(request: LawRequest) -> Composite:
    options = request.options
    gamma = request.resolved_gamma()
    nv = request.model.nv
    if isinstance(options.weight, list) and len(options.weight) != nv:
        raise LawOptionError("composite.weight", f"expected one value per joint ({nv}), got {len(options.weight)}")
    try:
        return Composite(
            request.model,
            request.parameterization,
            gamma,
            filter_bandwidth=options.filter_bandwidth,
            weight=options.weight,
            forgetting=options.forgetting,
            gain_bound=options.gain_bound,
        )
    except InvalidParameter as exc:
        raise LawOptionError("composite.gain_bound" if "gain_bound" in str(exc) else "composite", str(exc)) from None


register_law(
    LawEntry(
        "composite",
        _build,
        options=CompositeSpec,
        order=1,
        summary="Slotine & Li (1989): tracking plus filtered-torque prediction error, least-squares gain",
    )
)
