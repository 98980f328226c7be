r"""Computed torque with a fixed model (the baseline the adaptive controller is judged against).

.. math:: \tau = \hat M\ddot q_r + \hat C(q,\dot q)\dot q_r + \hat g + \hat B\dot q - K_D s

This is Slotine–Li with adaptation switched off: the same :math:`\Lambda`, :math:`K_D` and model
structure, with the parameters frozen at the model's (e.g. the nominal, payload-free URDF).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..gains import Gains
from ..regressor import Dynamics
from .base import Controller

__all__ = ["ComputedTorque"]


class ComputedTorque(Controller):
    """Computed torque on a fixed model.

    Args:
        model: The model the controller believes (viscous friction from ``model.damping``).
        gains: :math:`\\Lambda`, :math:`K_D`.
        name: Label for reports.
        jit: Let :class:`~adaptrack.simulation.Simulation`'s ideal continuous loop run this
            controller on the compiled path (:mod:`adaptrack.compiled`, plan ``known``: the same
            formula, results equal to rounding); ``False``, or a fixed model with Coulomb
            friction, keeps the NumPy loop. :meth:`evaluate` itself is always NumPy.
    """

    def __init__(self, model: pin.Model, gains: Gains, *, name: str = "computed_torque", jit: bool = True):
        super().__init__(gains)
        self.name = name
        self.dynamics = Dynamics(model)
        self._empty = np.zeros(0)
        from ..compiled import applies

        self.jit = bool(jit) and applies(self)

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        tau = np.empty(self.dynamics.nv)
        ComputedTorque.evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau, self._empty)
        return tau, self._empty

    def evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau_out, rate_out):
        err = self.errors_into(q, dq, q_d, dq_d, ddq_d)
        self.dynamics.reference_torque(q, dq, err.dq_r, err.ddq_r, out=tau_out)
        tau_out -= np.matmul(self.gains.K_D, err.s, out=self._kd_s)
