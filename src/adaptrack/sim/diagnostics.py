"""Post-hoc diagnostics of a run, from its logged arrays (the hot loop is untouched).

:func:`compute_diagnostics` is what :class:`~adaptrack.sim.simulation.Simulation` attaches to a
result when asked (``diagnostics=True``): excitation over a sliding window, the parameter error
within the identifiable and the excited subspaces, and the pseudo-inertia of every adapted body.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np

from adaptrack.control import SlotineLi
from adaptrack.model.regressor import Dynamics
from adaptrack.sim.results import Diagnostics, Result

__all__ = ["clipping_record", "compute_diagnostics"]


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
    from adaptrack.model.identifiability import cached_base_parameters, row_space_projector
    from adaptrack.model.physical import min_eigenvalue

    controller = sim.controller
    if not isinstance(controller, SlotineLi) or result.theta_hat is None or len(result.time) < 2:
        return None
    param = controller.parameterization
    space = param.space
    step = max(1, int(round(stride / sim.dt)))
    idx = np.arange(0, len(result.time), step)
    h = step * sim.dt
    lam = controller.gains.Lambda
    dyn = Dynamics.for_space(sim.robot.model, space)
    p = param.size
    K_D = controller.gains.K_D
    if param.kind == "base":
        K, rank = param.reading, param.size
    else:
        base = cached_base_parameters(sim.robot, space, seed=sim.seed)
        K, rank = base.K, base.rank
    adapted_bodies = []
    if param.kind != "base":
        # Only bodies whose ten parameters are all estimated (the adapted coordinates determine
        # them): the pseudo-inertia of a body of which only combinations are estimated depends on
        # an arbitrary lift (the least-norm one of lumped), not on the estimates.
        adapted_bodies = [
            b for b in range(space.n_bodies) if np.linalg.matrix_rank(param.basis[space.body_slice(b)]) == 10
        ]
    truth = np.array(sim.plant.theta)
    w = max(1, int(round(sim.diagnostics_window / h)))
    # One pass over the run, a block of diagnostic instants at a time: nothing of the length of
    # the run is held but the outputs (a few numbers per instant). The windowed excitation is
    # cumulative_j - cumulative_{j-w} as before (the running sum and a ring of the last w sums),
    # the run's row space the triangular factor of its stacked regressor, updated per block.
    m = idx.size
    w = min(w, max(1, m))  # a window longer than the run: the whole run (the same numbers, no larger ring)
    lam_min, cond = np.empty(m), np.empty(m)
    identifiable = np.empty(m)
    phys = np.empty((m, len(adapted_bodies))) if adapted_bodies else None
    weighted = np.zeros((p, p))  # int (YP)^T K_D^-1 (YP) dt: the slow parameter dynamics
    running = np.zeros((p, p))
    ring = np.zeros((w, p, p))  # cumulative sums of the last w instants
    triangular = np.zeros((0, space.size))
    # Up to 4096 instants (41 s at 10 ms) one block: the arrays of one whole pass, bit for bit
    # (the stacked regressor is ~4 KB per instant for Panda); a longer run goes by 512.
    block = m if m <= 4096 else 512
    for b0 in range(0, m, block):
        at = idx[b0 : b0 + block]
        q_d, dq_d, ddq_d = sim.trajectory.sample(result.time[at])
        q, dq = result.q[at], result.dq[at]
        e, de = q - q_d, dq - dq_d
        dq_r = dq_d - e @ lam.T
        ddq_r = ddq_d - de @ lam.T
        rows = np.empty((at.size, sim.robot.nv, space.size))
        windowed = np.empty((at.size, p, p))
        for i in range(at.size):
            full = dyn.slotine_li_regressor(q[i], dq[i], dq_r[i], ddq_r[i])
            rows[i] = full
            adapted = param.adapted_regressor(full)
            gram = adapted.T @ adapted * h
            weighted += adapted.T @ np.linalg.solve(K_D, adapted) * h
            running = running + gram
            j = b0 + i
            windowed[i] = running - ring[j % w] if j >= w else running
            ring[j % w] = running
        eig = np.linalg.eigvalsh(windowed)
        low = eig[:, 0]
        lam_min[b0 : b0 + at.size] = low
        with np.errstate(divide="ignore", invalid="ignore"):
            cond[b0 : b0 + at.size] = np.where(low > 1e-12 * np.maximum(eig[:, -1], 1e-300), eig[:, -1] / low, np.inf)
        if block == m:  # one block: the whole stack, as row_space_projector takes it
            triangular = rows.reshape(-1, space.size)
        else:  # W = QR block by block: [R; rows] has the same row space and singular values
            triangular = cast(np.ndarray, np.linalg.qr(np.vstack([triangular, rows.reshape(-1, space.size)]), mode="r"))
        # Parameter error in the full space, per diagnostic instant.
        theta_hat_full = result.theta_hat[at] @ param.basis.T + param.known
        error_full = theta_hat_full - truth[result.phase[at]]
        identifiable[b0 : b0 + at.size] = np.linalg.norm(error_full @ K.T, axis=1)
        if phys is not None:
            phys[b0 : b0 + at.size] = np.column_stack(
                [min_eigenvalue(theta_hat_full[:, space.body_slice(b)]) for b in adapted_bodies]
            )
    projector = row_space_projector(triangular)
    excited = np.empty(m)
    for b0 in range(0, m, block):  # the excited part needs the run's whole row space: a second, cheap pass
        at = idx[b0 : b0 + block]
        error_full = result.theta_hat[at] @ param.basis.T + param.known - truth[result.phase[at]]
        excited[b0 : b0 + at.size] = np.linalg.norm(error_full @ projector, axis=1)
    bodies: tuple[str, ...]
    physical_note: str | None
    bodies, physical_note = (), "base parameters: a base vector is a representative of its class, not a physical body"
    if param.kind != "base":
        bodies = tuple(space.body_names[b] for b in adapted_bodies)
        if adapted_bodies:
            physical_note = None
        else:
            physical_note = "no body has all ten inertial parameters estimated (the others are not estimates of a body)"
    return Diagnostics(
        time=result.time[idx],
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


def clipping_record(sim, result) -> dict:
    """How often the plant clipped the torque at the effort limits, per joint (samples of the log).

    The Pinocchio plant clips only with ``plant.saturation``; the MuJoCo plant at its motors'
    ``ctrlrange`` (by default only with ``plant.saturation`` too). A sample of joint j counts when
    the applied torque sits at the limit and differs from the command.

    Returns:
        ``{"clips": False}`` for a plant that never clips, else ``{"clips": True, "by": ...,
        "limits": {joint: N m}, "samples_clipped": {joint: count}, "samples": N}``.
    """
    external = getattr(sim, "external_plant", None)
    if external is not None:
        limits = np.asarray(getattr(external, "torque_limits", np.full(len(result.joint_names), np.inf)), float)
        by = "the MuJoCo motors' ctrlrange" if external.engine == "mujoco" else f"{external.label} motor limits"
    elif getattr(sim, "saturation", False):
        limits, by = np.asarray(sim.torque_limits, float), "plant.saturation"
    else:
        return {"clips": False}
    if not np.any(np.isfinite(limits)):
        return {"clips": False}
    names = list(result.joint_names)
    counts = np.zeros(len(names), dtype=np.int64)
    if result.tau_command is not None and result.time.size:
        tau, command = np.asarray(result.tau), np.asarray(result.tau_command)[: result.time.size]
        at_limit = np.abs(tau) >= limits * (1 - 1e-12)
        counts = np.count_nonzero(at_limit & (tau != command), axis=0)
    return {
        "clips": True,
        "by": by,
        "limits": {j: (float(v) if math.isfinite(v) else None) for j, v in zip(names, limits)},
        "samples_clipped": {j: int(c) for j, c in zip(names, counts)},
        "samples": int(result.time.size),
    }
