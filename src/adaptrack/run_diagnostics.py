"""Post-hoc diagnostics of a run, from its logged arrays (the hot loop is untouched).

:func:`compute_diagnostics` is what :class:`~adaptrack.simulation.Simulation` attaches to a
result when asked (``diagnostics=True``): excitation over a sliding window, the parameter error
within the identifiable and the excited subspaces, and the pseudo-inertia of every adapted body.
"""

from __future__ import annotations

import numpy as np

from .controllers import SlotineLi
from .regressor import Dynamics
from .results import Diagnostics, Result

__all__ = ["compute_diagnostics"]


def compute_diagnostics(sim, result: Result, stride: float = 0.01) -> Diagnostics | None:
    r"""Post-hoc diagnostics of a run from its logged arrays (the hot loop is untouched).

    Every ``stride`` seconds: the excitation :math:`\int_{t-T_w}^{t} (YP)^T(YP)\,d\tau` of the
    adapted Slotine–Li regressor over the window :math:`T_w` (its smallest eigenvalue and
    condition number), the parameter error within the identifiable subspace
    :math:`\|K\tilde\theta\|` (base parameters of the robot) and within what this run
    excited (:math:`\|\Pi\tilde\theta\|`, :math:`\Pi` the projector on the row space of
    the run's stacked regressor), and the smallest eigenvalue of the pseudo-inertia of every
    adapted body (< 0: not a physical body). ``None`` for a non-adaptive controller.
    """
    from .identification import cached_base_parameters, row_space_projector
    from .physical import min_eigenvalue

    controller = sim.controller
    if not isinstance(controller, SlotineLi) or result.theta_hat is None or len(result.time) < 2:
        return None
    param = controller.parameterization
    space = param.space
    step = max(1, int(round(stride / sim.dt)))
    idx = np.arange(0, len(result.time), step)
    h = step * sim.dt
    _, _, ddq_d = sim.trajectory.sample(result.time[idx])
    lam = controller.gains.Lambda
    e, de = result.e[idx], result.dq[idx] - result.dq_d[idx]
    dq_r = result.dq_d[idx] - e @ lam.T
    ddq_r = ddq_d - de @ lam.T
    dyn = Dynamics.for_space(sim.robot.model, space)
    p = param.size
    grams = np.empty((idx.size, p, p))
    K_D = controller.gains.K_D
    weighted = np.zeros((p, p))  # int (YP)^T K_D^-1 (YP) dt: the slow parameter dynamics
    rows = np.empty((idx.size, sim.robot.nv, space.size))
    for j, k in enumerate(idx):
        full = dyn.slotine_li_regressor(result.q[k], result.dq[k], dq_r[j], ddq_r[j])
        rows[j] = full
        adapted = param.adapted_regressor(full)
        grams[j] = adapted.T @ adapted * h
        weighted += adapted.T @ np.linalg.solve(K_D, adapted) * h
    cumulative = np.cumsum(grams, axis=0)
    w = max(1, int(round(sim.diagnostics_window / h)))
    windowed = cumulative.copy()
    windowed[w:] -= cumulative[:-w]
    eig = np.linalg.eigvalsh(windowed)
    lam_min = eig[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        cond = np.where(lam_min > 1e-12 * np.maximum(eig[:, -1], 1e-300), eig[:, -1] / lam_min, np.inf)
    # Parameter error in the full space, per logged sample.
    theta_hat_full = result.theta_hat[idx] @ param.basis.T + param.known
    truth_full = np.array(sim.plant.theta)[result.phase[idx]]
    error_full = theta_hat_full - truth_full
    if param.kind == "base":
        K, rank = param.reading, param.size
    else:
        base = cached_base_parameters(sim.robot, space, seed=sim.seed)
        K, rank = base.K, base.rank
    identifiable = np.linalg.norm(error_full @ K.T, axis=1)
    projector = row_space_projector(rows.reshape(-1, space.size))
    excited = np.linalg.norm(error_full @ projector, axis=1)
    bodies, phys = (), None
    physical_note = "base parameters: a base vector is a representative of its class, not a physical body"
    if param.kind != "base":
        # Only bodies whose ten parameters are all estimated (the adapted coordinates determine
        # them): the pseudo-inertia of a body of which only combinations are estimated depends on
        # an arbitrary lift (the least-norm one of lumped), not on the estimates.
        adapted_bodies = [b for b in range(space.n_bodies)
                          if np.linalg.matrix_rank(param.basis[space.body_slice(b)]) == 10]
        bodies = tuple(space.body_names[b] for b in adapted_bodies)
        if adapted_bodies:
            phys = np.column_stack([min_eigenvalue(theta_hat_full[:, space.body_slice(b)]) for b in adapted_bodies])
            physical_note = None
        else:
            physical_note = "no body has all ten inertial parameters estimated (the others are not estimates of a body)"
    return Diagnostics(
        time=result.time[idx].copy(),
        window=sim.diagnostics_window,
        excitation_min_eig=lam_min,
        excitation_cond=cond,
        identifiable_error=identifiable,
        excited_error=excited,
        base_rank=int(rank),
        excited_rank=int(round(np.trace(projector))),
        bodies=bodies,
        pseudo_inertia_min_eig=phys,
        information_matrix=weighted,
        physical_note=physical_note,
    )
