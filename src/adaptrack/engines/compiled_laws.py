r"""The general loop of the native engine: modified laws and the realistic plant.

The plain compiled loop (:class:`~adaptrack.engines.compiled.CompiledGradient.run_rk4`) is the lesson's:
the gradient law, the controller reading the true state, the plant receiving the commanded
torque. This loop adds, with the same workspace and Pinocchio plans (``columns``, ``basis``,
``body``) and a second workspace, the law's (:class:`~adaptrack.engines.compiled_layout.LawWorkspace`):

* the continuous **realistic plant**: sensor noise on :math:`q`, :math:`\dot q` (the
  controller's regressor evaluated at the measurement) and torque noise and saturation
  (:math:`\operatorname{sat}(\tau(1 + \sigma\xi))` into ABA), the noise drawn per step and held
  over its four stages as in :func:`~adaptrack.engines.reference.continuous_loop`;
* the **physically consistent** law (:class:`~adaptrack.control.laws.PhysicallyConsistent`):
  :math:`\dot{\hat\theta}_b = -\gamma_b H_b^{-1}(Y^Ts)_b` with :math:`H_b^{-1}` in closed form
  (:func:`~adaptrack.model.physical.logdet_hessian_solve`: :math:`S \mapsto JSJ`, two 4×4 products);
* the **composite** law (:class:`~adaptrack.control.laws.Composite`): per stage one
  ``computeJointJacobiansTimeVariation`` at the measurement, whose joint Jacobians, their time
  variation and the bodies' placements give the generalized-momentum regressors; it also holds the filters, the
  prediction error and the Riccati equation of P(t) (the law's internal states ride in the
  RK4 state after the estimates);
* the **robust modifications** (:class:`~adaptrack.control.laws.Robust`) except the physical-floor
  projection: dead-zone, σ-modification, per-parameter bounds; and **saturation awareness**
  (the law's s zeroed on joints whose command is at its limit).

All of it in the continuous mode (:meth:`GeneralLoop.run_rk4`) and in the sampled one
(:meth:`GeneralLoop.run_sampled`: the law at the samples, the controller's states advanced by
Euler over the period and taking effect at the next sample, the torque held).

What it reads is the controller's declaration (the law's ``gain`` / ``constants``, the
modifications' ``settings``), never the law's code. The arithmetic is the reference's in plain
loops; results agree with the reference engine to rounding (``tests/engines/test_compiled_laws.py``).

This module builds the two workspaces; :meth:`GeneralLoop.run_rk4` and
:meth:`GeneralLoop.run_sampled` run them through the bridge's C++ loop (:mod:`adaptrack.engines.native`;
``adaptrack/laws.hpp``, ``adaptrack/general_loop.hpp``, ``computeJointJacobiansTimeVariation``
called in C++), chunk by chunk: no Python per step (``tests/engines/test_native_laws.py``).
"""

from __future__ import annotations

import weakref

import numpy as np

from adaptrack.engines.compiled import drive_chunks
from adaptrack.engines.compiled_layout import LawDims, LawForm, LawWorkspace, Plan
from adaptrack.model import physical

__all__ = ["GeneralLoop", "general_loop_for", "law_refusal"]

#: Laws the general loop holds (declared ``form``).
LAW_FORMS = {"gradient": LawForm.GRADIENT, "physically_consistent": LawForm.PHYSICAL, "composite": LawForm.COMPOSITE}


def law_refusal(controller) -> str | None:
    """Why the general continuous loop cannot run ``controller`` (``None``: it can), from its declaration."""
    declared = controller.declaration
    if declared.form != "slotine_li":
        return f"controller '{declared.form}' has no compiled plan with these options"
    law = declared.law
    if law.form not in LAW_FORMS:
        return f"law '{law.name}' ({law.form}) has no compiled plan"
    if law.internal_states and law.form != "composite":
        return f"law '{law.name}' carries internal states (not in the compiled kernels)"
    if declared.settings.get("physical_floor") is not None:
        return (
            "the physical-floor projection (eigen-decomposition and active set per step) is not in the compiled kernels"
        )
    return None


_LOOPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def general_loop_for(controller, workspace) -> GeneralLoop:
    """The general loop of ``controller`` on its compiled ``workspace`` (built once, kept with the controller)."""
    loop = _LOOPS.get(controller)
    if loop is None:
        loop = _LOOPS[controller] = GeneralLoop(controller, workspace)
    return loop


class GeneralLoop:
    """The law workspace of one controller and the general continuous RK4 loop on it.

    Args:
        controller: A :class:`~adaptrack.control.SlotineLi` that :func:`law_refusal` accepts.
        workspace: Its :class:`~adaptrack.engines.compiled.CompiledGradient` (plan, gains, RK4 fields).
    """

    def __init__(self, controller, workspace):
        if workspace.plan == Plan.KNOWN:
            raise ValueError("the general loop is the adaptive controller's")
        declared = controller.declaration
        law, settings = declared.law, declared.settings
        nv, p = workspace.nv, workspace.p
        constants = law.constants
        n_bodies = len(constants.get("body_index", ()))
        n_viscous = len(constants.get("viscous_index", ()))
        lw = LawWorkspace(
            LawDims(
                nv,
                p,
                workspace.ws.known.size,
                n_bodies,
                n_viscous,
                10 * (controller.dynamics.model.njoints - 1) if law.form == "composite" else 0,
                law.internal_states,
            )
        )
        lw.law = LAW_FORMS[law.form]
        self.momentum_model = None
        if law.form == "composite":  # the momentum regressors' kinematics: the controller's model, own data
            self.momentum_model = controller.dynamics.model
            self.momentum_data = self.momentum_model.createData()
        if law.form == "gradient":
            gamma = np.asarray(law.gain, dtype=float)
            lw.gamma_full = np.count_nonzero(gamma - np.diag(np.diag(gamma))) != 0
            lw.gamma[:] = np.reshape(gamma, lw.gamma.shape)
        elif law.form == "composite":
            lw.ni = law.internal_states
            lw.lf, lw.forget = constants["filter_bandwidth"], constants["forgetting"]
            lw.kbound = constants["gain_bound"] if constants["gain_bound"] is not None else np.inf
            lw.r[:] = constants["weight"]
            lw.grav[:] = constants["gravity"]
            model = controller.dynamics.model  # which joints (velocity columns) support each body
            support = lw.sup  # (bodies, nv), zeroed
            for joint in range(1, model.njoints):
                for ancestor in model.supports[joint]:
                    if ancestor > 0:
                        support[joint - 1, model.joints[ancestor].idx_v] = 1.0
            param = controller.parameterization  # [P_phi | theta_k]: the known part as one more column
            lw.baug[:] = np.hstack([param.basis, param.known[:, None]])
            if param.columns is not None:
                lw.selection = True
                lw.csel[:] = param.columns
        elif law.form == "physically_consistent":
            lw.nb, lw.nvisc = n_bodies, n_viscous
            lw.vgamma = constants["viscous_gamma"]
            lw.vlog = constants["viscous_rule"] == "log"
            lw.bidx[:] = np.reshape(constants["body_index"], lw.bidx.shape)
            lw.bgam[:] = constants["gamma"]
            lw.vidx[:] = constants["viscous_index"]
            lw.eb[:] = physical.PSEUDO_INERTIA_BASIS.reshape(lw.eb.shape)
            lw.pinv[:] = physical.DUAL_INVERSE_FLAT.reshape(lw.pinv.shape)
        if "robust" in declared.modifications:
            lw.sigma, lw.deadzone = settings["sigma"], settings["deadzone"]
            lw.center[:] = settings["center"]
            if settings["lower"] is not None:
                lw.bounds = True
                lw.lower[:] = settings["lower"]
                lw.upper[:] = settings["upper"]
        if "saturation_aware" in declared.modifications:
            lw.sat_aware = True
            lw.satlim[:] = settings["torque_limits"]
        self.lw, self.workspace = lw, workspace

    def bind_realistic(self, limits: np.ndarray | None, bound: float | None) -> None:
        """Torque limits of the saturated plant (or ``None``) and the divergence bound (``None``: finiteness only)."""
        w = self.workspace.ws
        w.saturation = limits is not None
        if limits is not None:
            w.lim[:] = limits
        w.bound = np.inf if bound is None else bound

    def run_rk4(self, bridge, x0, desired, states, torques, commands, phases, noise, progress=None, chunk=4096) -> int:
        """Integrate ``states.shape[0] - 1`` RK4 steps from ``x0``; logs into ``states``, ``torques``, ``commands``.

        Args:
            bridge: The loaded native bridge (:func:`adaptrack.engines.native.bridge`), whose C++
                loop (adaptrack/general_loop.hpp) runs each chunk.
            x0, desired, phases, progress, chunk: As for
                :meth:`~adaptrack.engines.compiled.CompiledGradient.run_rk4` (the desired motion asked
                for chunk by chunk, :func:`~adaptrack.engines.compiled.chunk_plan`).
            states, torques, commands: Logs, shapes (n, 2 nv + p), (n, nv) (applied), (n, nv)
                (commanded); row 0 of ``states`` is set.
            noise: ``(q [rad], dq [rad/s], torque factor)`` per step, each (n, nv) or ``None``.

        Returns:
            ``-1`` when every step stayed finite (and within the bound), else the step k whose
            update (or commanded torque) left it.
        """
        w = self.workspace
        nv = w.nv
        empty = np.zeros((0, nv))
        noise_q, noise_dq, noise_tau = (empty if a is None else np.ascontiguousarray(a, dtype=float) for a in noise)
        w.x[:] = x0
        return self._run_native(
            bridge, desired, states, torques, commands, phases, (noise_q, noise_dq, noise_tau), 0, progress, chunk
        )

    def run_sampled(
        self,
        bridge,
        x0,
        desired,
        states,
        torques,
        commands,
        phases,
        control_steps,
        noise,
        progress=None,
        chunk=4096,
    ) -> int:
        """The sampled loop: the law every ``control_steps`` steps (ZOH torque, Euler over the period), plant RK4.

        The arithmetic of the reference's sampled loop (:func:`~adaptrack.engines.reference.sampled_loop`
        with :class:`~adaptrack.control.step.StepController`, Euler), in the order of
        :meth:`~adaptrack.engines.compiled.CompiledGradient.run_sampled`.

        Args:
            bridge, x0, desired, states, torques, commands, phases, control_steps, progress, chunk: As
                for :meth:`~adaptrack.engines.compiled.CompiledGradient.run_sampled`.
            noise: ``(q, dq, tau factor)`` per control sample, each (samples, nv) or ``None``.

        Returns:
            ``-1`` when the run stayed within the bound, else the step k whose update left it.
        """
        w = self.workspace
        nv = w.nv
        empty = np.zeros((0, nv))
        noise_q, noise_dq, noise_tau = (empty if a is None else np.ascontiguousarray(a, dtype=float) for a in noise)
        w.x[:] = x0
        return self._run_native(
            bridge,
            desired,
            states,
            torques,
            commands,
            phases,
            (noise_q, noise_dq, noise_tau),
            control_steps,
            progress,
            chunk,
        )

    def _run_native(
        self, bridge, desired, states, torques, commands, phases, noise, control_steps, progress, chunk
    ) -> int:
        """``run_rk4`` (``control_steps`` 0) / ``run_sampled`` as the bridge's C++ loop, one call per chunk.

        Each chunk of :func:`~adaptrack.engines.compiled.chunk_plan` is one call on views from row
        ``base`` (states, torques, commands, the noise rows from ``base`` per step or
        ``base // control_steps`` per sample, the phase switches shifted by ``-base``) over its
        local steps ``start .. stop - 1``; the last ABA result (``ddq``) and both workspaces carry
        from one call to the next (:meth:`CompiledGradient._run_native
        <adaptrack.engines.compiled.CompiledGradient._run_native>`'s contract).
        """
        w = self.workspace
        robot = bridge.models([(w.model, w.data)])
        plants = bridge.models([(m, d) for _, m, d in phases])
        momentum = None if self.momentum_model is None else bridge.models([(self.momentum_model, self.momentum_data)])
        switches = np.array([first for first, _, _ in phases], dtype=np.int64)
        joint = -1 if w.joint is None else int(w.joint)
        ddq = np.zeros(w.nv)
        per = max(1, control_steps)

        def loop(table, base, start, stop):
            i0 = base // per
            return bridge.general(
                w.ws.array,
                self.lw.array,
                table,
                states[base:],
                torques[base:],
                commands[base:],
                tuple(a[i0:] for a in noise),
                robot,
                plants,
                switches - base,
                joint,
                momentum,
                control_steps,
                ddq,
                start,
                stop,
            )

        return drive_chunks(loop, desired, states.shape[0], chunk, per, progress)
