r"""The gradient law of Slotine & Li (1987): :math:`\dot{\hat\phi} = -\Gamma Y^T s`."""

from __future__ import annotations

import numpy as np

from adaptrack.control.gains import as_spd
from adaptrack.control.laws.base import AdaptationLaw, LawDeclaration
from adaptrack.control.laws.registry import LawEntry, LawRequest, register_law

__all__ = ["Gradient"]


class Gradient(AdaptationLaw):
    r"""Gradient update :math:`\dot{\hat\phi} = -\Gamma Y^T s`.

    With :math:`V = \tfrac12 s^T M s + \tfrac12\tilde\phi^T\Gamma^{-1}\tilde\phi` the closed loop
    gives :math:`\dot V = -s^T K_D s` (lesson, eq. of section 6.2).

    Args:
        gamma: Adaptation gain :math:`\Gamma`, SPD: scalar, diagonal (p,) or matrix (p, p).
        size: Number of adapted parameters p.
    """

    name = "gradient"
    form = "gradient"

    def __init__(self, gamma, size: int):
        self.gamma = as_spd("Gamma", gamma, size)
        self._diagonal = np.count_nonzero(self.gamma - np.diag(np.diag(self.gamma))) == 0
        self._gamma_diag = np.diag(self.gamma).copy()
        self._gamma_inv = np.linalg.inv(self.gamma)
        self._neg_gamma_diag = -self._gamma_diag
        self._projected = np.empty(size)

    @property
    def declaration(self) -> LawDeclaration:
        """A gradient law with the constant gain :attr:`gamma` (a copy)."""
        return LawDeclaration(
            self.name, self.form, "continuous", self.n_internal, self.needs_context, self.gamma.copy()
        )

    def rate(self, regressor, s, phi_hat):
        projected = regressor.T @ s
        if self._diagonal:
            return -self._gamma_diag * projected
        return -(self.gamma @ projected)

    def rate_into(self, regressor, s, phi_hat, out):
        projected = np.matmul(regressor.T, s, out=self._projected)
        if self._diagonal:
            np.multiply(self._neg_gamma_diag, projected, out=out)  # (-g) p == -(g p) exactly
        else:
            np.negative(np.matmul(self.gamma, projected, out=out), out=out)

    def gain_times(self, ctx, vector):
        return self.gamma @ vector

    def lyapunov(self, phi_error, internal=None, phi_hat=None):
        r""":math:`\tfrac12\tilde\phi^T\Gamma^{-1}\tilde\phi` per sample."""
        phi_error = np.atleast_2d(phi_error)
        return 0.5 * np.einsum("ni,ij,nj->n", phi_error, self._gamma_inv, phi_error)


def _build(request: LawRequest) -> Gradient:
    return Gradient(request.resolved_gamma(), request.parameterization.size)


register_law(LawEntry("gradient", _build, summary="Slotine & Li (1987): dphi/dt = -Gamma Y^T s", order=0))
