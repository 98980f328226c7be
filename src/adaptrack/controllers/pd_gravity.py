r"""PD plus gravity compensation: :math:`\tau = \hat g(q) - K_D s = \hat g - K_D(\dot e + \Lambda e)`."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..gains import Gains
from ..regressor import Dynamics
from .base import Controller

__all__ = ["PDGravity"]


class PDGravity(Controller):
    """PD on the filtered error plus the fixed model's gravity torque.

    Args:
        model: Model whose gravity is compensated.
        gains: :math:`\\Lambda` (so :math:`K_P = K_D\\Lambda`), :math:`K_D`.
        name: Label for reports.
    """

    def __init__(self, model: pin.Model, gains: Gains, *, name: str = "pd_gravity"):
        super().__init__(gains)
        self.name = name
        self.dynamics = Dynamics(model)
        self._empty = np.zeros(0)

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        tau = np.empty(self.dynamics.nv)
        PDGravity.evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau, self._empty)
        return tau, self._empty

    def evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau_out, rate_out):
        err = self.errors_into(q, dq, q_d, dq_d, ddq_d)
        gravity = pin.computeGeneralizedGravity(self.dynamics.model, self.dynamics.data, q)
        np.subtract(gravity, np.matmul(self.gains.K_D, err.s, out=self._kd_s), out=tau_out)
