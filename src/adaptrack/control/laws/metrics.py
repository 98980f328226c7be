r"""Estimation metrics for comparing update laws: identifiable error and its settling time.

Along a motion only the combinations of parameters in the **row space** of the stacked
regressor are identifiable (the base parameters). With the stacked adapted regressor
:math:`\bar Y = [Y(q_d, \dot q_d, \ddot q_d)P]_{t_k}` and its SVD :math:`\bar Y = U S V^T`, the
identifiable part of an error is :math:`V_r^T\tilde\phi` (:math:`V_r` the right singular vectors
with :math:`\sigma > \text{rtol}\,\sigma_{\max}`). On the desired motion the Slotine–Li
regressor is Pinocchio's standard one (:math:`\dot q_r = \dot q = \dot q_d`).

The relative identifiable error is :math:`\|V_r^T(\hat\phi - \phi)\| / \|V_r^T\phi\|`.
:math:`V_rV_r^T` is :func:`adaptrack.model.identifiability.row_space_projector` of the same stacked
regressor (checked in the tests); this module only adds the per-sample relative error and its
settling time used by ``benchmarks/adaptation_laws.py``.
"""

from __future__ import annotations

import numpy as np

from adaptrack.model.regressor import Dynamics

__all__ = ["identifiable_basis", "identifiable_error", "settling_time"]


def identifiable_basis(model, parameterization, trajectory, times, rtol: float = 1e-6) -> np.ndarray:
    """:math:`V_r`, shape (p, r): an orthonormal basis of the identifiable adapted directions.

    Args:
        model: Nominal Pinocchio model.
        parameterization: The adapted parameterization.
        trajectory: The desired motion (a :class:`~adaptrack.control.trajectories.Trajectory`).
        times: Sample times [s] to stack.
        rtol: Relative singular-value threshold of the rank.

    """
    dyn = Dynamics(model)
    q, dq, ddq = trajectory.sample(np.asarray(times, float))
    rows = [parameterization.adapted_regressor(dyn.standard_regressor(q[k], dq[k], ddq[k])) for k in range(len(q))]
    stacked = np.vstack(rows)
    _, sv, vt = np.linalg.svd(stacked, full_matrices=False)
    rank = int(np.sum(sv > rtol * sv[0]))
    return vt[:rank].T


def identifiable_error(theta_hat: np.ndarray, theta_true: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Relative identifiable error per sample, shape (N,)."""
    err = (np.atleast_2d(theta_hat) - np.atleast_2d(theta_true)) @ basis
    ref = np.atleast_2d(theta_true) @ basis
    return np.linalg.norm(err, axis=1) / np.linalg.norm(ref, axis=1)


def settling_time(time: np.ndarray, error: np.ndarray, level: float = 0.01) -> float:
    """First time after which ``error`` stays at or below ``level`` (``inf`` if it never does)."""
    above = np.flatnonzero(error > level)
    if above.size == 0:
        return float(time[0])
    last = int(above[-1])
    return float(time[last + 1]) if last + 1 < len(time) else float("inf")
