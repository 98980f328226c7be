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
        # Hot-path buffers and the cheapest exact way to form Y P (see _adapted_regressor).
        nv, size = self.dynamics.nv, parameterization.size
        # Same memory layout as Parameterization.adapted_regressor's result (a column selection
        # is Fortran-ordered, a basis product C-ordered): BLAS sums in a layout-dependent order,
        # and the hot path must reproduce it bit for bit.
        order = "F" if parameterization.columns is not None else "C"
        self._adapted = np.empty((nv, size), order=order)
        self._known_tau = np.empty(nv)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return self.parameterization.names

    def initial_state(self) -> np.ndarray:
        return np.concatenate([self.initial_estimates, np.zeros(self.law.n_internal)])

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        tau = np.empty(self.dynamics.nv)
        rate = np.empty(self.parameterization.size)
        self.evaluate_into(q, dq, q_d, dq_d, ddq_d, state, tau, rate)
        return tau, rate

    def evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau_out, rate_out):
        r""":math:`\tau = Y P\hat\phi + Y\theta_k - K_D s` and the law's rate, in place."""
        err = self.errors_into(q, dq, q_d, dq_d, ddq_d)
        phi_hat = state[: self.parameterization.size]
        regressor_full = self.dynamics.slotine_li_regressor(q, dq, err.dq_r, err.ddq_r)
        regressor = self._adapted_regressor(regressor_full)
        np.matmul(regressor, phi_hat, out=tau_out)
        if self._has_known:
            tau_out += np.matmul(regressor_full, self._known, out=self._known_tau)
        tau_out -= np.matmul(self.gains.K_D, err.s, out=self._kd_s)
        self.law.rate_into(regressor, err.s, phi_hat, rate_out)

    def _adapted_regressor(self, regressor_full: np.ndarray) -> np.ndarray:
        """:meth:`Parameterization.adapted_regressor` into a reused buffer (same values, same layout)."""
        param = self.parameterization
        if param.columns is not None:
            return np.take(regressor_full, param.columns, axis=1, out=self._adapted, mode="clip")
        return np.matmul(regressor_full, param.basis, out=self._adapted)

    def full_estimates(self, phi_hat: np.ndarray) -> np.ndarray:
        """The full parameter vector implied by the adapted estimates."""
        return self.parameterization.to_full(phi_hat)
