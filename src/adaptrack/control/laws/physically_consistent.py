r"""Physically consistent adaptation: natural gradient in the log-det geometry of each body.

For every adapted body :math:`b` with ten inertial parameters :math:`\theta_b` and pseudo-inertia
:math:`J(\theta_b)` (:mod:`adaptrack.model.physical`), take the barrier
:math:`\psi_b(\theta_b) = -\log\det J(\theta_b)` and its Hessian
:math:`H_b = \nabla^2\psi_b(\hat\theta_b)` (the Riemannian metric of Lee, Kwon & Park 2018).
The mirror-descent / natural-gradient law (Lee, Wensing & Park 2019; Wensing & Slotine 2020) is

.. math:: \dot{\hat\theta}_b = -\gamma_b\, H_b^{-1}\,(Y^T s)_b .

With the Bregman divergence :math:`D_{\psi}(\theta\|\hat\theta)`,
:math:`\tfrac{d}{dt}D_\psi(\theta_b\|\hat\theta_b) = \tilde\theta_b^T H_b\,\dot{\hat\theta}_b`, so

.. math:: V = \tfrac12 s^TMs + \sum_b \gamma_b^{-1} D_{\psi_b}(\theta_b\,\|\,\hat\theta_b)
          + V_{\mathrm{friction}},\qquad \dot V = -s^TK_Ds .

:math:`D_\psi(\theta\|\hat\theta) \to \infty` as :math:`J(\hat\theta)` approaches the boundary of
the positive-definite cone, so along the (continuous-time) closed loop :math:`J(\hat\theta_b)`
stays positive definite: every estimate is a realizable rigid body. The metric scales itself
with the body (:math:`H^{-1}` is small in the directions of small inertias), so one γ suits all
ten parameters.

Viscous coefficients are not in any pseudo-inertia. Two rules:

* ``"log"`` (default): mirror descent with :math:`\psi = -\log b`:
  :math:`\dot{\hat b} = -\gamma_v \hat b^2 (Y^Ts)_b`, Bregman term
  :math:`\gamma_v^{-1}(b/\hat b - \log(b/\hat b) - 1)`; keeps :math:`\hat b > 0`;
* ``"gradient"``: :math:`\dot{\hat b} = -\gamma_v (Y^Ts)_b`, Lyapunov term
  :math:`\tfrac12\gamma_v^{-1}\tilde b^2`.

Applies to selection parameterizations where each adapted body has all ten of its inertial
parameters adapted (``full``, ``payload_only``, or a ``subset`` listing whole bodies), plus any
viscous coefficients.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator

from adaptrack.control.laws.base import AdaptationLaw, LawContext, LawDeclaration
from adaptrack.control.laws.registry import LawEntry, LawOptionError, LawRequest, register_law
from adaptrack.errors import InvalidParameter
from adaptrack.model import physical
from adaptrack.model.parameters import INERTIAL_NAMES
from adaptrack.schema_types import Real, Strict, finite

__all__ = ["PhysicalLawSpec", "PhysicallyConsistent", "body_groups"]


def body_groups(parameterization):
    """Adapted-parameter indices grouped by body, and the viscous ones.

    Returns:
        ``(bodies, body_index, viscous)``: names of the adapted bodies, an int array of shape
        (n_adapted_bodies, 10) with the positions in φ of each body's ten parameters (in
        Pinocchio's order), and the positions of the viscous coefficients.

    Raises:
        InvalidParameter: A body only partly adapted, or a non-selection parameterization.

    """
    param = parameterization
    if param.columns is None:
        raise InvalidParameter(
            f"the physically consistent law needs whole bodies adapted (full, payload_only or a "
            f"subset of whole bodies); a '{param.kind}' parameterization mixes parameters"
        )
    space = param.space
    where = {int(c): i for i, c in enumerate(param.columns)}
    bodies, rows, viscous = [], [], []
    for b, body in enumerate(space.body_names):
        cols = range(10 * b, 10 * b + 10)
        present = [c in where for c in cols]
        if not any(present):
            continue
        if not all(present):
            missing = [f"{body}.{INERTIAL_NAMES[k]}" for k, ok in enumerate(present) if not ok]
            raise InvalidParameter(f"the physically consistent law adapts whole bodies: body '{body}' misses {missing}")
        bodies.append(body)
        rows.append([where[c] for c in cols])
    for c, i in where.items():
        if c >= space.n_inertial:
            viscous.append(i)
    if not bodies:
        raise InvalidParameter("the physically consistent law needs at least one adapted body")
    return tuple(bodies), np.array(rows, dtype=int), np.array(sorted(viscous), dtype=int)


class PhysicallyConsistent(AdaptationLaw):
    r"""Natural-gradient adaptation on the pseudo-inertias (log-det metric), per body.

    Args:
        parameterization: Selection parameterization with whole bodies adapted.
        gamma: γ of the log-det metric: one value for every body, or a mapping body -> γ
            (with an optional ``default``), all > 0.
        viscous_gamma: :math:`\gamma_v` of the viscous coefficients, > 0.
        viscous_rule: ``"log"`` (positive-keeping mirror descent) or ``"gradient"``.

    """

    name = "physically_consistent"
    form = "physically_consistent"
    needs_context = True

    def __init__(self, parameterization, gamma=1.0, *, viscous_gamma: float = 0.1, viscous_rule: str = "log"):
        self.parameterization = parameterization
        self.size = parameterization.size
        self.bodies, self.body_index, self.viscous_index = body_groups(parameterization)
        if isinstance(gamma, Mapping):
            default = gamma.get("default")
            unknown = [k for k in gamma if k != "default" and k not in self.bodies]
            if unknown:
                raise InvalidParameter(f"gamma: unknown adapted bodies {unknown} (adapted: {list(self.bodies)})")
            values = [gamma.get(b, default) for b in self.bodies]
            if any(v is None for v in values):
                raise InvalidParameter(
                    f"gamma: no value for bodies "
                    f"{[b for b, v in zip(self.bodies, values, strict=True) if v is None]}; "
                    "give 'default'"
                )
        else:
            values = [gamma] * len(self.bodies)
        self.gamma = np.array([float(v) for v in values])
        if not np.all(np.isfinite(self.gamma)) or np.any(self.gamma <= 0):
            raise InvalidParameter(f"gamma must be > 0 for every body, got {self.gamma}")
        if not (np.isfinite(viscous_gamma) and viscous_gamma > 0):
            raise InvalidParameter(f"viscous_gamma must be > 0, got {viscous_gamma}")
        if viscous_rule not in ("log", "gradient"):
            raise InvalidParameter(f"viscous_rule must be 'log' or 'gradient', got {viscous_rule!r}")
        self.viscous_gamma = float(viscous_gamma)
        self.viscous_rule = viscous_rule

    def check_initial(self, phi0: np.ndarray) -> None:
        """Refuse initial estimates outside the physical set (the barrier is infinite there)."""
        theta = phi0[self.body_index]
        for body, t in zip(self.bodies, theta, strict=True):
            if not physical.is_physical(t):
                raise InvalidParameter(
                    f"physically consistent law: initial estimate of body '{body}' "
                    "is not a physical "
                    f"rigid body (pseudo-inertia min eigenvalue {physical.min_eigenvalue(t):.3g})"
                )
        if self.viscous_rule == "log" and np.any(phi0[self.viscous_index] <= 0):
            raise InvalidParameter(
                "physically consistent law, viscous_rule 'log': initial viscous estimates must be > 0"
            )

    def _natural(self, phi_hat, vector):
        """γ H⁻¹ v per body and the viscous metric, i.e. the law's gain applied to ``vector``."""
        out = np.empty_like(vector)
        # H^-1 v in closed form (physical.logdet_hessian_solve): J S J, no 10 x 10 solve.
        natural = physical.logdet_hessian_solve(phi_hat[self.body_index], vector[self.body_index])
        out[self.body_index] = self.gamma[:, None] * natural
        if self.viscous_index.size:
            v = self.viscous_index
            scale = self.viscous_gamma * (phi_hat[v] ** 2 if self.viscous_rule == "log" else 1.0)
            out[v] = scale * vector[v]
        return out

    @property
    def declaration(self) -> LawDeclaration:
        """The natural-gradient law with its constants (copies): bodies, γ per body, viscous rule."""
        constants = {
            "body_index": self.body_index.copy(),
            "gamma": self.gamma.copy(),
            "viscous_index": self.viscous_index.copy(),
            "viscous_gamma": self.viscous_gamma,
            "viscous_rule": self.viscous_rule,
        }
        return LawDeclaration(self.name, self.form, "continuous", self.n_internal, self.needs_context, None, constants)

    def rate(self, regressor, s, phi_hat):
        return -self._natural(phi_hat, regressor.T @ s)

    def rate_into(self, regressor, s, phi_hat, out):
        out[:] = self.rate(regressor, s, phi_hat)

    def gain_times(self, ctx: LawContext, vector):
        return self._natural(ctx.phi_hat, vector)

    def lyapunov(self, phi_error, internal=None, phi_hat=None):
        r""":math:`\sum_b \gamma_b^{-1}D_\psi(\theta_b\|\hat\theta_b)` + friction, per sample."""
        if phi_hat is None:
            raise InvalidParameter("the physically consistent law's Lyapunov function needs the estimates")
        phi_hat = np.atleast_2d(phi_hat)
        truth = phi_hat - np.atleast_2d(phi_error)
        D = physical.logdet_divergence(truth[:, self.body_index], phi_hat[:, self.body_index])  # (N, nb)
        V = np.sum(np.atleast_2d(D) / self.gamma, axis=1)
        if self.viscous_index.size:
            b, bh = truth[:, self.viscous_index], phi_hat[:, self.viscous_index]
            if self.viscous_rule == "log":
                r = b / bh
                V += np.sum(r - np.log(r) - 1.0, axis=1) / self.viscous_gamma
            else:
                V += 0.5 * np.sum((bh - b) ** 2, axis=1) / self.viscous_gamma
        return V


class PhysicalLawSpec(Strict):
    """``adaptation.physically_consistent``: options of the log-det natural-gradient law."""

    viscous_gamma: Annotated[Real, Field(gt=0, description="gain of the viscous coefficients")] = 0.1
    viscous_rule: Literal["log", "gradient"] = "log"

    _check_finite = field_validator("viscous_gamma", mode="before")(finite)


def _build(request: LawRequest) -> PhysicallyConsistent:
    options = request.options
    gamma = request.gamma
    if not isinstance(gamma, (int, float, Mapping)):
        raise LawOptionError(
            "gamma",
            "law 'physically_consistent' takes one gamma (scalar) for every body, or a mapping body -> gamma "
            "(the log-det metric scales each body's ten parameters itself); the viscous gain is "
            "physically_consistent.viscous_gamma",
        )
    try:
        return PhysicallyConsistent(
            request.parameterization, gamma, viscous_gamma=options.viscous_gamma, viscous_rule=options.viscous_rule
        )
    except InvalidParameter as exc:
        if str(exc).startswith("gamma"):
            raise LawOptionError("gamma", f"law 'physically_consistent': {exc}") from None
        message = f"law 'physically_consistent': {exc}"
        raise LawOptionError("controller.parameterization", message, absolute=True) from None


register_law(
    LawEntry(
        "physically_consistent",
        _build,
        options=PhysicalLawSpec,
        order=2,
        summary="natural gradient in each body's log-det geometry: estimates stay realizable",
    )
)
