r"""Computed torque: inverse dynamics of the controller's model plus PD on :math:`e, \dot e`.

.. math:: \tau = \hat M(q)\,(\ddot q_d - K_v\dot e - K_p e) + \hat C(q,\dot q)\dot q + \hat g(q)
          + \hat B\dot q

(Spong, Hutchinson & Vidyasagar, *Robot Modeling and Control*, ch. 8; Slotine & Li, *Applied
Nonlinear Control*, 9.1.) On an exact model the error obeys :math:`\ddot e + K_v\dot e + K_p e
= 0`. One RNEA pass evaluates it: ``rnea(q, q̇, a)`` is :math:`M a + C(q,\dot q)\dot q + g`.

Default gains (:func:`default_gains`) are model-independent and put both poles of every joint's
error at the rate of Slotine–Li's sliding surface: :math:`K_v = 2\Lambda`,
:math:`K_p = \Lambda^2`, so that :math:`\ddot e + K_v\dot e + K_p e = (\tfrac{d}{dt} + \Lambda)^2 e`
(critically damped; diagonal when :math:`\Lambda` is). Slotine–Li's own nominal error dynamics
:math:`(\tfrac{d}{dt} + \hat M^{-1}K_D)(\tfrac{d}{dt} + \Lambda)e` have the same slow pole
:math:`\Lambda` (the surface :math:`s = 0`); the textbook chooses computed torque's gains for the
error dynamics alone, never from the (possibly wrong) model it carries (docs/baselines.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from adaptrack.control.base import Controller
from adaptrack.control.gains import Gains
from adaptrack.control.registry import ControllerEntry, ControllerRequest, register_controller
from adaptrack.errors import InvalidParameter

__all__ = ["ComputedTorque", "PDGains", "default_gains"]


class PDGains:
    r"""Position and velocity gains of computed torque or PD control.

    Args:
        K_p: :math:`K_p`, shape (nv, nv): [1/s^2] for computed torque (an acceleration per
            rad), [N m/rad] for PD.
        K_v: :math:`K_v`, shape (nv, nv): [1/s] for computed torque, [N m s/rad] for PD.
        source: How they were chosen (``"given"`` or the derivation), recorded in summary.json.
    """

    def __init__(self, K_p, K_v, source: str = "given"):
        K_p = np.array(K_p, dtype=float)
        K_v = np.array(K_v, dtype=float)
        if K_p.ndim != 2 or K_p.shape[0] != K_p.shape[1] or K_v.shape != K_p.shape:
            raise InvalidParameter(
                f"K_p and K_v: expected two square matrices of one size, got shapes {K_p.shape} and {K_v.shape}"
            )
        if not (np.all(np.isfinite(K_p)) and np.all(np.isfinite(K_v))):
            raise InvalidParameter("K_p and K_v: entries must be finite")
        self.K_p, self.K_v, self.source = K_p, K_v, source

    def as_dict(self) -> dict:
        """``{"K_p": rows, "K_v": rows, "source": ...}`` for summary.json."""
        return {"K_p": self.K_p.tolist(), "K_v": self.K_v.tolist(), "source": self.source}


def default_gains(gains: Gains) -> PDGains:
    r"""Computed-torque gains with both error poles of each mode at :math:`\Lambda`, independent of any model.

    Args:
        gains: The scenario's :math:`\Lambda` [1/s] (:math:`K_D` is not used).

    Returns:
        :math:`K_v = 2\Lambda` [1/s], :math:`K_p = \Lambda^2` [1/s^2]: the error obeys
        :math:`(\tfrac{d}{dt} + \Lambda)^2 e = 0` on an exact model.
    """
    lam = np.asarray(gains.Lambda, dtype=float)
    return PDGains(lam @ lam, 2.0 * lam, DEFAULT_GAINS_SOURCE)


#: How the default gains were chosen, as summary.json records it.
DEFAULT_GAINS_SOURCE = (
    "default: K_v = 2 Lambda, K_p = Lambda^2 (both error poles at Lambda, critically damped; "
    "independent of the controller's model)"
)


class ComputedTorque(Controller):
    r"""Inverse-dynamics (computed-torque) control on a fixed model.

    Args:
        model: The model the controller believes, or one per plant payload phase (the oracle).
        gains: The scenario's :math:`\Lambda`, :math:`K_D` (used for :math:`s` in reports and,
            when ``pd_gains`` is ``None``, for the default :math:`K_p, K_v`).
        pd_gains: :math:`K_p` [1/s^2], :math:`K_v` [1/s]; default :func:`default_gains`.
        q0: Unused (the default gains no longer depend on a configuration); kept for callers.
        name: Label for reports.
    """

    form = "computed_torque"

    def __init__(
        self,
        model: pin.Model | Sequence[pin.Model],
        gains: Gains,
        pd_gains: PDGains | None = None,
        *,
        q0: np.ndarray | None = None,
        name: str = "computed_torque",
        **legacy,
    ):
        if "jit" in legacy:  # the 0.2 signature: that controller is FixedModel now
            raise InvalidParameter(
                "ComputedTorque(..., jit=) is the 0.2 frozen Slotine-Li baseline, renamed FixedModel "
                "(scenario type 'fixed_model'); ComputedTorque is now inverse dynamics + PD (docs/baselines.md)"
            )
        if legacy:
            raise TypeError(f"ComputedTorque got unexpected keyword arguments {sorted(legacy)}")
        super().__init__(gains)
        self.name = name
        self._set_models(model)
        nv = self.dynamics.nv
        if pd_gains is None:
            pd_gains = default_gains(gains)
        if pd_gains.K_p.shape != (nv, nv):
            raise InvalidParameter(f"K_p, K_v: expected ({nv}, {nv}), got {pd_gains.K_p.shape}")
        self.pd_gains = pd_gains
        self._empty = np.zeros(0)
        self._acc = np.empty(nv)
        self._scratch = np.empty(nv)

    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state):
        tau = np.empty(self.dynamics.nv)
        ComputedTorque.evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau, self._empty)
        return tau, self._empty

    def evaluate_into(self, q, dq, q_d, dq_d, ddq_d, state, tau_out, rate_out):
        dyn = self.dynamics
        e = np.subtract(q, q_d, out=self._err.e)
        de = np.subtract(dq, dq_d, out=self._err.de)
        acc = np.subtract(ddq_d, np.matmul(self.pd_gains.K_v, de, out=self._acc), out=self._acc)
        acc -= np.matmul(self.pd_gains.K_p, e, out=self._scratch)
        tau_out[...] = pin.rnea(dyn.model, dyn.data, q, dq, acc)  # M a + C(q, q̇) q̇ + g
        dyn.add_joint_friction(dq, tau_out, self._scratch)


def _build(request: ControllerRequest) -> ComputedTorque:
    pd = request.pd_gains or default_gains(request.gains)
    return ComputedTorque(request.model, request.gains, pd, name=request.label)


register_controller(
    ControllerEntry(
        "computed_torque",
        _build,
        builds=ComputedTorque,
        takes_pd_gains=True,
        order=20,
        summary="inverse dynamics of the controller's model plus PD on e, de (K_p [1/s^2], K_v [1/s])",
    )
)
