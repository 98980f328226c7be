r"""PD plus gravity compensation (Takegaki & Arimoto 1981) and plain PD.

.. math:: \tau = -K_p e - K_v\dot e + \hat g(q)\qquad\text{(PD + gravity)},\qquad
          \tau = -K_p e - K_v\dot e\qquad\text{(PD)}

Default gains: the torque-level feedback of Slotine–Li's :math:`-K_D s`, i.e.
:math:`K_v = K_D`, :math:`K_p = K_D\Lambda` (:func:`default_pd_gains`). Neither controller
has a feed-forward of the desired motion, so neither tracks a moving reference exactly even
on a perfect model; PD + gravity regulates a set point globally (the classic result).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from adaptrack.control.base import Controller
from adaptrack.control.computed_torque import PDGains
from adaptrack.control.gains import Gains
from adaptrack.control.registry import ControllerEntry, ControllerRequest, register_controller

__all__ = ["PD", "PDGravity", "default_pd_gains"]


def default_pd_gains(gains: Gains) -> PDGains:
    r""":math:`K_p = K_D\Lambda` [N m/rad], :math:`K_v = K_D` [N m s/rad]: Slotine–Li's :math:`-K_D s`."""
    return PDGains(
        gains.K_D @ gains.Lambda, gains.K_D.copy(), "derived: K_p = K_D Lambda, K_v = K_D (Slotine-Li's -K_D s)"
    )


class PD(Controller):
    r"""PD on the joint errors, no model.

    Args:
        model: The robot's model (only its size is used).
        gains: The scenario's :math:`\Lambda`, :math:`K_D` (defaults of ``pd_gains``).
        pd_gains: :math:`K_p` [N m/rad], :math:`K_v` [N m s/rad]; default :func:`default_pd_gains`.
        name: Label for reports.
    """

    form = "pd"
    _gravity = False

    def __init__(
        self,
        model: pin.Model | Sequence[pin.Model],
        gains: Gains,
        pd_gains: PDGains | None = None,
        *,
        name: str | None = None,
    ):
        super().__init__(gains)
        self.name = name or ("pd_gravity" if self._gravity else "pd")
        self._set_models(model)
        self.pd_gains = default_pd_gains(gains) if pd_gains is None else pd_gains
        self._empty = np.zeros(0)
        self._scratch = np.empty(self.dynamics.nv)

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        tau = np.empty(self.dynamics.nv)
        type(self).evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau, self._empty)
        return tau, self._empty

    def evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau_out, rate_out):
        e = np.subtract(q, q_d, out=self._err.e)
        de = np.subtract(dq, dq_d, out=self._err.de)
        np.matmul(self.pd_gains.K_p, e, out=tau_out)
        tau_out += np.matmul(self.pd_gains.K_v, de, out=self._scratch)
        np.negative(tau_out, out=tau_out)
        if self._gravity:
            dyn = self.dynamics
            tau_out += pin.computeGeneralizedGravity(dyn.model, dyn.data, q)


class PDGravity(PD):
    r"""PD plus the fixed model's gravity torque :math:`\hat g(q)` (arguments as :class:`PD`)."""

    form = "pd_gravity"
    _gravity = True


def _build_pd_gravity(request: ControllerRequest) -> PDGravity:
    return PDGravity(request.model, request.gains, request.pd_gains, name=request.label)


def _build_pd(request: ControllerRequest) -> PD:
    return PD(request.model, request.gains, request.pd_gains, name=request.label)


register_controller(
    ControllerEntry(
        "pd_gravity",
        _build_pd_gravity,
        builds=PDGravity,
        takes_pd_gains=True,
        order=30,
        summary="PD plus the model's gravity torque (K_p [N m/rad], K_v [N m s/rad])",
    )
)
register_controller(
    ControllerEntry(
        "pd", _build_pd, builds=PD, takes_pd_gains=True, order=40, summary="PD on the joint errors, no model"
    )
)
