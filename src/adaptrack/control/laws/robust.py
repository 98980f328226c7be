r"""Robust modifications of any update law: dead-zone, σ-modification, projection.

Applied by :class:`~adaptrack.control.SlotineLi` around the law's rate, in this order:

1. **dead-zone** on :math:`\|s\|` (continuous form, so RK4 sees no jump): the law is fed
   :math:`s_\Delta = s\,\max(0,\ 1 - \delta/\|s\|)`; adaptation driven by the tracking error
   stops inside the ball :math:`\|s\| \le \delta` where noise dominates. (A composite law's
   prediction term is not dead-zoned.)
2. **σ-modification** (Ioannou & Kokotović):
   :math:`\dot{\hat\phi} \mathrel{+}= -\sigma\,G(\hat\phi - \phi_0)`
   with :math:`G` the law's own current gain (:math:`\Gamma`, :math:`P(t)`, or
   :math:`\gamma H^{-1}`) and :math:`\phi_0` the initial estimates (the prior). Leaks the
   estimates back to the prior: bounded under bounded disturbances, at the price of a bias.
3. **projection** (Ioannou & Sun's smooth-less projection operator), one or both of

   * per-parameter bounds :math:`[\ell_i, u_i]`: a rate component pushing an estimate out of
     its interval is zeroed at the bound (exact for a diagonal gain);
   * the physically consistent set with a floor,
     :math:`\lambda_{\min}(J(\hat\theta_b)) \ge \epsilon`
     for every adapted body (convex: :math:`J` is linear, :math:`\lambda_{\min}` concave). At the
     floor, with :math:`n = \nabla_\phi\lambda_{\min} = [u^TE_au]` (u the eigenvector), a rate
     with :math:`n^T\dot{\hat\phi} < 0` is replaced by
     :math:`\dot{\hat\phi} - G n\,(n^T\dot{\hat\phi})/(n^TGn)` (projection in the law's metric;
     several eigenvalues at the floor are handled jointly, :math:`\dot{\hat\phi} + GN\mu` with
     :math:`N^TGN\mu` solving the violated constraints),
     which keeps :math:`\dot V \le -s^TK_Ds` when the truth lies in the set. If a discrete
     step has overshot (:math:`\lambda_{\min} < \epsilon`), the rate is corrected to
     :math:`n^T\dot{\hat\phi} = (\epsilon - \lambda_{\min})/t_r` (back to the floor in ~t_r).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from adaptrack.errors import InvalidParameter
from adaptrack.model import physical

__all__ = ["Robust"]


@dataclass
class Robust:
    """Robust modification settings (all off by default).

    Attributes:
        sigma: σ >= 0 [1/s] of the σ-modification (0: off).
        deadzone: δ >= 0 on ‖s‖ [rad/s] (0: off).
        lower, upper: Per adapted parameter bounds, shape (p,) (±inf where unbounded), or None.
        physical_floor: ε of the physically consistent projection (None: off).
        body_index: Positions in φ of each adapted body's ten parameters, (n_bodies, 10);
            needed by the physical projection.
        center: φ₀ of the σ-modification (set by the controller to its initial estimates).
        restore_time: t_r [s] of the physical projection's return to the floor after a
            discrete step overshot it (continuous time never does).
        physical_layer: Width of the boundary layer above the floor where the projection
            phases in smoothly (default: the floor itself), so RK4 does not chatter on a switch.

    """

    sigma: float = 0.0
    deadzone: float = 0.0
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    physical_floor: float | None = None
    body_index: np.ndarray | None = None
    center: np.ndarray | None = None
    restore_time: float = 0.02
    physical_layer: float | None = None

    def __post_init__(self):
        if not (np.isfinite(self.sigma) and self.sigma >= 0):
            raise InvalidParameter(f"sigma must be >= 0, got {self.sigma}")
        if not (np.isfinite(self.deadzone) and self.deadzone >= 0):
            raise InvalidParameter(f"deadzone must be >= 0, got {self.deadzone}")
        if (self.lower is None) != (self.upper is None):
            raise InvalidParameter("give both lower and upper bounds (use ±inf for a free side)")
        if self.lower is not None:
            self.lower = np.asarray(self.lower, float)
            self.upper = np.asarray(self.upper, float)
            if np.any(self.lower >= self.upper):
                raise InvalidParameter("every lower bound must be below its upper bound")
        if self.physical_floor is not None:
            if not (np.isfinite(self.physical_floor) and self.physical_floor >= 0):
                raise InvalidParameter(f"physical projection floor must be >= 0, got {self.physical_floor}")
            if self.body_index is None or len(self.body_index) == 0:
                raise InvalidParameter("physical projection needs whole adapted bodies")

    @property
    def active(self) -> bool:
        """Whether any modification is on."""
        return bool(self.sigma > 0 or self.deadzone > 0 or self.lower is not None or self.physical_floor is not None)

    def check_initial(self, phi0: np.ndarray, names) -> None:
        """Initial estimates must satisfy the projection constraints."""
        if self.lower is not None:
            assert self.upper is not None  # given together (__post_init__)
            bad = np.flatnonzero((phi0 < self.lower) | (phi0 > self.upper))
            if bad.size:
                i = int(bad[0])
                raise InvalidParameter(
                    f"projection: initial estimate of '{names[i]}' ({phi0[i]:.6g}) "
                    "is outside its bounds "
                    f"[{self.lower[i]:.6g}, {self.upper[i]:.6g}]"
                )
        if self.physical_floor is not None:
            lam = physical.min_eigenvalue(phi0[self.body_index])
            if np.any(np.atleast_1d(lam) < self.physical_floor):
                raise InvalidParameter(
                    f"projection: initial pseudo-inertia min eigenvalues {np.atleast_1d(lam)} "
                    f"are below the floor {self.physical_floor:g}"
                )

    def filter_s(self, s: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The dead-zoned filtered error into ``out``."""
        if self.deadzone > 0:
            norm = float(np.sqrt(s @ s))
            factor = 0.0 if norm <= self.deadzone else 1.0 - self.deadzone / norm
            np.multiply(s, factor, out=out)
        else:
            out[...] = s
        return out

    def modify(self, law, ctx, rate: np.ndarray) -> None:
        """σ-modification and projection of the φ̂ rate, in place."""
        phi = ctx.phi_hat
        if self.sigma > 0:
            rate -= self.sigma * law.gain_times(ctx, phi - self.center)
        if self.lower is not None:
            out = ((phi >= self.upper) & (rate > 0)) | ((phi <= self.lower) & (rate < 0))
            rate[out] = 0.0
        if self.physical_floor is not None:  # last: physical consistency has the last word
            assert self.body_index is not None  # required with the floor (__post_init__)
            J = physical.pseudo_inertia(phi[self.body_index])
            values, vectors = np.linalg.eigh(J)
            normals: list[np.ndarray] = []
            targets: Any = []  # floats, then their array
            weights: Any = []
            layer = self.physical_layer if self.physical_layer is not None else max(self.physical_floor, 1e-12)
            for b, k in zip(
                *np.nonzero(values <= self.physical_floor + layer), strict=True
            ):  # eigenvalues near the floor
                u = vectors[b, :, k]
                normal = np.zeros_like(phi)
                normal[self.body_index[b]] = np.einsum("i,aij,j->a", u, physical.PSEUDO_INERTIA_BASIS, u)
                normals.append(normal)
                # Below the floor (a discrete step overshot it) the rate also restores the
                # floor with time constant ``restore_time``: dλ/dt = (ε − λ)/t_r along G n.
                targets.append(max(0.0, (self.physical_floor - values[b, k]) / self.restore_time))
                # Smooth onset across the layer [ε, ε + layer]: fraction of the correction applied.
                weights.append(min(1.0, (self.physical_floor + layer - values[b, k]) / layer))
            if normals:
                N = np.array(normals).T  # (p, a)
                slopes = N.T @ rate
                targets, weights = np.array(targets), np.array(weights)
                # Lower bound of each final slope: the target inside the floor, phased in across
                # the layer (weight 0: no requirement beyond what the rate already does).
                bound = weights * targets + (1.0 - weights) * np.minimum(slopes, targets)
                active = np.zeros(len(bound), dtype=bool)
                for _ in range(len(bound)):  # active set: grows until no bound is violated
                    active |= slopes < bound - 1e-15 * np.abs(bound)
                    if not np.any(slopes[active] < bound[active] - 1e-15):
                        break
                    Na = N[:, active]
                    GN = np.column_stack([law.gain_times(ctx, n) for n in Na.T])
                    mu = np.linalg.lstsq(Na.T @ GN, bound[active] - slopes[active], rcond=None)[0]
                    rate += GN @ mu
                    slopes = N.T @ rate
