"""A run's logged arrays as a :class:`~adaptrack.sim.results.Result` (the same for every engine).

The tracking errors, the filtered error, the estimates against the truth of each payload phase
and the Lyapunov function along the run; and the :class:`~adaptrack.errors.SimulationDiverged`
error with the partial result when a loop stopped early.
"""

from __future__ import annotations

import time as _time
import weakref
from typing import cast

import numpy as np
import pinocchio as pin

from adaptrack.control import SlotineLi
from adaptrack.errors import SimulationDiverged
from adaptrack.sim.results import Result
from adaptrack.sim.signals import BLOCK_ROWS, Derivation, Signal

__all__ = ["lyapunov_along_run", "lyapunov_note", "raise_diverged", "result_of_run"]


def raise_diverged(sim, k, x, tau, states, torques, started, bound=None):
    """Raise :class:`SimulationDiverged` for step ``k`` with the partial result (samples up to the last finite one)."""
    nv = sim.robot.nv
    names = list(sim.robot.joint_names)
    if bound is not None:
        ok = lambda v: np.isfinite(v) & (np.abs(v) <= bound)  # noqa: E731
    else:
        ok = np.isfinite
    if not ok(tau).all():
        quantity, index, time = "tau", int(np.flatnonzero(~ok(tau))[0]), k * sim.dt
    else:
        bad = int(np.flatnonzero(~ok(x))[0])
        time = (k + 1) * sim.dt
        if bad < nv:
            quantity, index = "q", bad
        elif bad < 2 * nv:
            quantity, index = "dq", bad - nv
        else:
            quantity, index = "theta_hat", bad - 2 * nv
            names = list(sim.controller.parameter_names) or [str(i) for i in range(index + 1)]
    # Keep the samples whose state and torque are finite (sample k itself when only x_{k+1} is bad).
    count = max(1, k if quantity == "tau" else k + 1)
    partial = sim.finish(result_of_run(sim, states, torques, count, started, completed=False))
    label = names[index] if index < len(names) else str(index)
    raise SimulationDiverged(time, quantity, label, partial, bound=bound)


def result_of_run(sim, states, torques, count, started, *, completed) -> Result:
    """The :class:`~adaptrack.sim.results.Result` of the first ``count`` logged samples of ``sim``.

    The result holds the log itself (views of ``states`` and ``torques``, no copies), the
    sample times, phases and V; the desired motion, the errors and the truth per sample are
    :class:`~adaptrack.sim.signals.Signal` objects computed from it on access (they sample the
    trajectory at the sample times themselves: the bits the loop used).
    """
    nv = sim.robot.nv
    controller = sim.controller
    states = states[:count]
    q = states[:, :nv]
    dq = states[:, nv : 2 * nv]
    time = np.arange(count) * sim.dt
    phase = np.searchsorted(sim.plant.phase_steps, np.arange(count), side="right") - 1
    theta_hat = truth = lyap = truth_by_phase = None
    names: tuple[str, ...] = ()
    adaptive = isinstance(controller, SlotineLi)
    if adaptive:
        p = controller.parameterization.size
        theta_hat = states[:, 2 * nv : 2 * nv + p]
        names = controller.parameter_names
        truth_by_phase = np.array([controller.parameterization.from_full(t) for t in sim.plant.theta])
    derivation = Derivation(sim.dt, q, dq, sim.trajectory, controller.gains.Lambda, phase, truth_by_phase)
    signal = lambda name, width: cast(np.ndarray, Signal(derivation, name, count, width))  # noqa: E731 - array-like
    e, s = signal("e", nv), signal("s", nv)
    if adaptive:
        assert theta_hat is not None  # set above for an adaptive controller
        truth = signal("theta_true", p)
        note = lyapunov_note(sim, controller)
        if note is None:
            lyap = np.empty(count)
            for a in range(0, count, BLOCK_ROWS):  # by blocks: every term is a function of its row
                rows = slice(a, min(a + BLOCK_ROWS, count))
                phi_hat = theta_hat[rows]
                lyap[rows] = lyapunov_along_run(
                    sim,
                    q[rows],
                    s[rows],
                    phi_hat - truth[rows],
                    phase[rows],
                    controller,
                    states[rows, 2 * nv + p :],
                    phi_hat,
                )
    else:
        note = f"not an adaptive controller ({controller.name})"
    return Result(
        controller=controller.name,
        robot=sim.robot.name,
        joint_names=tuple(sim.robot.joint_names),
        parameter_names=names,
        time=time,
        q=q,
        dq=dq,
        q_d=signal("q_d", nv),
        dq_d=signal("dq_d", nv),
        e=e,
        s=s,
        tau=torques[:count],
        theta_hat=theta_hat,
        theta_true=truth,
        V=lyap,
        phase=phase,
        event_times=tuple(step * sim.dt for step in sim.plant.phase_steps[1:]),
        completed=completed,
        wall_time=_time.perf_counter() - started,
        V_note=note,
    )


_NOTES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # simulation -> (its V note,), once


def lyapunov_note(sim, controller: SlotineLi) -> str | None:
    """Why V is not computed for ``sim``, or ``None`` when it is (worked out once per simulation).

    V is the Lyapunov function only when the controller's model can equal the plant's in
    every payload phase, in the identifiable sense: directions of the parameters that the
    regressor never sees (zero torque at every state) do not count.
    """
    if not sim.lyapunov:
        return "not requested (lyapunov=False)"
    if sim in _NOTES:
        return _NOTES[sim][0]
    param = controller.parameterization
    note = None
    if not all(param.represents(t) for t in sim.plant.theta):
        from adaptrack.model.identifiability import cached_base_parameters

        null = cached_base_parameters(sim.robot, param.space, seed=sim.seed).null_basis
        for index, theta in enumerate(sim.plant.theta):
            unexplained = param.unrepresented(theta, null)
            if unexplained:
                when = sim.plant.phase_steps[index] * sim.dt
                shown = ", ".join(unexplained[:5]) + (
                    f" (+{len(unexplained) - 5} more)" if len(unexplained) > 5 else ""
                )
                note = (
                    f"the controller's parameterization cannot represent the plant of payload phase {index} "
                    f"(from t = {when:g} s): {shown} differ from their held values in ways the torque shows"
                )
                break
    _NOTES[sim] = (note,)
    return note


def lyapunov_along_run(sim, q, s, phi_error, phase, controller: SlotineLi, internal=None, phi_hat=None) -> np.ndarray:
    r""":math:`V = \tfrac12 s^T M(q) s + \tfrac12\tilde\phi^T\Gamma^{-1}\tilde\phi` per sample."""
    # 1/2 s^T M(q) s is the kinetic energy at velocity s: one O(n) pass instead of CRBA
    # plus two products (equal to rounding; armature included, as in CRBA's M).
    kinetic = np.empty(q.shape[0])
    energy = pin.computeKineticEnergy
    for index, dyn in enumerate(sim.plant.dynamics):
        model, data = dyn.model, dyn.data
        rows = range(q.shape[0]) if len(sim.plant.dynamics) == 1 else np.flatnonzero(phase == index)
        for k in rows:
            kinetic[k] = energy(model, data, q[k], s[k])
    return kinetic + controller.law.lyapunov_along(phi_error, internal, phi_hat)  # the law's own function
