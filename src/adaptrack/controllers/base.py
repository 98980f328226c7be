r"""The controller interface and the filtered tracking error of the lesson.

.. math:: e = q - q_d,\quad \dot q_r = \dot q_d - \Lambda e,\quad
          \ddot q_r = \ddot q_d - \Lambda\dot e,\quad s = \dot q - \dot q_r = \dot e + \Lambda e
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..gains import Gains

__all__ = ["Controller", "TrackingErrors"]


@dataclass
class TrackingErrors:
    r"""Errors and reference motion at one instant (lesson, section 3).

    Attributes:
        e: Position error :math:`q - q_d`, shape (nv,).
        de: Velocity error :math:`\dot q - \dot q_d`, shape (nv,).
        s: Filtered error :math:`\dot e + \Lambda e`, shape (nv,).
        dq_r: Reference velocity :math:`\dot q_d - \Lambda e`, shape (nv,).
        ddq_r: Reference acceleration :math:`\ddot q_d - \Lambda\dot e`, shape (nv,).
    """

    e: np.ndarray
    de: np.ndarray
    s: np.ndarray
    dq_r: np.ndarray
    ddq_r: np.ndarray


class Controller(ABC):
    """A joint-torque controller, possibly with internal (adaptive) states.

    Subclasses implement :meth:`evaluate`; the simulation integrates the returned state rate
    jointly with the plant (the lesson's continuous mode).

    Attributes:
        name: Label used in reports and file names.
        gains: The tracking gains.
        n_states: Size of the controller's internal state (0 for fixed controllers).
    """

    name: str = "controller"
    n_states: int = 0

    def __init__(self, gains: Gains):
        self.gains = gains
        self._diagonal_lambda = np.count_nonzero(gains.Lambda - np.diag(np.diag(gains.Lambda))) == 0
        self._lambda_diag = np.diag(gains.Lambda).copy()

    def initial_state(self) -> np.ndarray:
        """Initial internal state, shape (n_states,)."""
        return np.zeros(0)

    def errors(self, q, dq, q_d, dq_d, ddq_d) -> TrackingErrors:
        """The lesson's filtered error and reference motion."""
        e = q - q_d
        de = dq - dq_d
        if self._diagonal_lambda:
            lam_e = self._lambda_diag * e
            lam_de = self._lambda_diag * de
        else:
            lam_e = self.gains.Lambda @ e
            lam_de = self.gains.Lambda @ de
        return TrackingErrors(e, de, de + lam_e, dq_d - lam_e, ddq_d - lam_de)

    def filtered_error(self, e: np.ndarray, de: np.ndarray) -> np.ndarray:
        r""":math:`s = \dot e + \Lambda e` for stacked samples, shapes (N, nv)."""
        return de + e @ self.gains.Lambda.T

    @abstractmethod
    def evaluate(self, q, dq, q_d, dq_d, ddq_d, state) -> tuple[np.ndarray, np.ndarray]:
        """Joint torque [N m] and internal-state rate.

        Args:
            q, dq: Measured joint positions [rad] and velocities [rad/s], shape (nv,).
            q_d, dq_d, ddq_d: Desired motion, shape (nv,).
            state: Internal state, shape (n_states,).

        Returns:
            ``(tau, state_rate)`` of shapes (nv,) and (n_states,).
        """

    # Adaptive controllers override these.
    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the adapted parameters (empty for fixed controllers)."""
        return ()
