r"""Interface of a parameter update law :math:`\dot{\hat\phi} = f(Y, s, \hat\phi, \dots)`."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = ["AdaptationLaw"]


class AdaptationLaw(ABC):
    """An update law for the adapted parameters.

    A law may carry its own internal states (e.g. a time-varying gain); ``n_internal`` says how
    many, and they are integrated with the rest of the closed loop. The gradient law has none.
    """

    #: Short name used in scenario files and reports.
    name: str = ""
    #: Size of the law's internal state (appended after the parameter estimates).
    n_internal: int = 0

    @abstractmethod
    def rate(self, regressor: np.ndarray, s: np.ndarray, phi_hat: np.ndarray) -> np.ndarray:
        r""":math:`\dot{\hat\phi}`, shape (p,).

        Args:
            regressor: Adapted regressor :math:`Y P`, shape (nv, p).
            s: Filtered tracking error, shape (nv,).
            phi_hat: Current estimates, shape (p,).
        """

    def rate_into(self, regressor: np.ndarray, s: np.ndarray, phi_hat: np.ndarray, out: np.ndarray) -> None:
        """:meth:`rate` written into ``out`` (the simulation's hot path); override to avoid copies."""
        out[:] = self.rate(regressor, s, phi_hat)

    @abstractmethod
    def lyapunov(self, phi_error: np.ndarray) -> np.ndarray:
        r"""The law's parameter term of the Lyapunov function, per sample.

        Args:
            phi_error: :math:`\tilde\phi = \hat\phi - \phi`, shape (N, p).

        Returns:
            Shape (N,).
        """
