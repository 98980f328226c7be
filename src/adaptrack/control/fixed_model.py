r"""The fixed-model passivity-based controller: Slotine–Li with its adaptation frozen.

.. math:: \tau = \hat M\ddot q_r + \hat C(q,\dot q)\dot q_r + \hat g + \hat B\dot q - K_D s

The same :math:`\Lambda`, :math:`K_D` and model structure as Slotine–Li, with the parameters
frozen at the controller's model (nominal URDF, a wrong model, or the true plant per payload
phase). This is what adaptrack called ``computed_torque`` before 0.3; computed torque in the
literature's sense (inverse dynamics plus PD on :math:`e, \dot e`) is
:class:`~adaptrack.control.ComputedTorque`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from adaptrack.control.base import Controller
from adaptrack.control.gains import Gains
from adaptrack.control.registry import ControllerEntry, ControllerRequest, register_controller

__all__ = ["FixedModel"]


class FixedModel(Controller):
    r"""Slotine–Li's control law on a fixed model (no adaptation).

    Args:
        model: The model the controller believes (viscous friction from ``model.damping``), or
            one model per plant payload phase (``model: true``, the oracle), switched by
            :meth:`~adaptrack.control.Controller.enter_phase`.
        gains: :math:`\Lambda`, :math:`K_D`.
        name: Label for reports.

    The compiled engines run it (plan ``known``: two polarized RNEAs of the fixed model per
    stage) unless the model has a Coulomb term or changes with the payload phase.
    """

    form = "fixed_model"

    def __init__(self, model: pin.Model | Sequence[pin.Model], gains: Gains, *, name: str = "fixed_model"):
        super().__init__(gains)
        self.name = name
        self._set_models(model)
        self._empty = np.zeros(0)

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        tau = np.empty(self.dynamics.nv)
        FixedModel.evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau, self._empty)
        return tau, self._empty

    def evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau_out, rate_out):
        err = self.errors_into(q, dq, q_d, dq_d, ddq_d)
        self.dynamics.reference_torque(q, dq, err.dq_r, err.ddq_r, out=tau_out)
        tau_out -= np.matmul(self.gains.K_D, err.s, out=self._kd_s)


def _build(request: ControllerRequest) -> FixedModel:
    return FixedModel(request.model, request.gains, name=request.label)


register_controller(
    ControllerEntry(
        "fixed_model",
        _build,
        builds=FixedModel,
        order=10,
        summary="Slotine-Li's law on a fixed model (adaptation frozen): same Lambda, K_D",
    )
)
