r"""The Slotine–Li adaptive controller (Slotine & Li 1987; lesson, section 6).

.. math:: \tau = Y(q,\dot q,\dot q_r,\ddot q_r)\,\hat\theta - K_D s,\qquad
          \hat\theta = \theta_k + P\hat\phi,\qquad \dot{\hat\phi} = \text{law}(YP, s, \hat\phi)

With the gradient law :math:`\dot{\hat\phi} = -\Gamma (YP)^T s` this is exactly the lesson's
:math:`\dot{\hat\theta} = -\Gamma Y^T s` in the adapted coordinates.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..adaptation import AdaptationLaw
from ..errors import InvalidParameter
from ..gains import Gains
from ..parameters import Parameterization
from ..regressor import Dynamics
from .base import Controller

__all__ = ["SlotineLi"]


class SlotineLi(Controller):
    """Adaptive tracking controller with a linear-in-parameters model.

    Args:
        model: The controller's nominal Pinocchio model (structure of the regressor).
        parameterization: Which parameters are adapted and the known rest.
        law: Update law, e.g. :class:`~adaptrack.adaptation.Gradient`.
        gains: :math:`\\Lambda`, :math:`K_D`.
        initial_estimates: :math:`\\hat\\phi(0)`, shape (p,).
        name: Label for reports.
    """

    def __init__(
        self,
        model: pin.Model,
        parameterization: Parameterization,
        law: AdaptationLaw,
        gains: Gains,
        initial_estimates: np.ndarray,
        *,
        name: str = "slotine_li",
    ):
        super().__init__(gains)
        self.name = name
        self.dynamics = Dynamics(model)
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

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.parameterization.names

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.initial_estimates, np.zeros(self.law.n_internal)])

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        err = self.errors(q, dq, q_d, dq_d, ddq_d)
        phi_hat = state[: self.parameterization.size]
        regressor_full = self.dynamics.slotine_li_regressor(q, dq, err.dq_r, err.ddq_r)
        regressor = self.parameterization.adapted_regressor(regressor_full)
        tau = regressor @ phi_hat
        if self._has_known:
            tau += regressor_full @ self._known
        tau -= self.gains.K_D @ err.s
        return tau, self.law.rate(regressor, err.s, phi_hat)

    def full_estimates(self, phi_hat: np.ndarray) -> np.ndarray:
        """The full parameter vector implied by the adapted estimates."""
        return self.parameterization.to_full(phi_hat)
