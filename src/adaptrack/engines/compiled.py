r"""The compiled workspace of the gradient-law Slotine–Li loop, and the drivers of the native loops.

The hot path of an adaptive run is, per RK4 stage: the tracking errors and the polarized
velocities, two Pinocchio regressor (or RNEA) passes, the torque
:math:`\tau = Y\hat\theta - K_D s`, the rate :math:`\dot{\hat\phi} = -\Gamma (YP)^T s`, the
plant's effort and ABA, and the RK4 bookkeeping. Written with NumPy that is some 25 small array
operations per stage at ~0.4 µs each, more than the Pinocchio work itself on a 7-DOF arm. The
native engine runs the whole loop in C++ (``_native.cpp``, ``adaptrack/controller.hpp``), calling
Pinocchio's C++ directly; this module builds what that loop reads and drives it chunk by chunk.

The arithmetic is the NumPy reference's (:meth:`SlotineLi.evaluate_into` in the loops of
:mod:`adaptrack.engines.reference`): the same formulas, the same polarization
(see :mod:`adaptrack.model.regressor`), the textbook RK4 combination in the same order; results agree
to rounding (tests compare the two at 1e-12). Matrix–vector products are plain loops, so the
results do not depend on the BLAS build either.

Everything the loop touches lives in one float64 array, the *workspace*, whose first slots
hold its sizes, flags and offsets. Python builds it through a typed structure,
:class:`~adaptrack.engines.compiled_layout.Workspace` (declared once: its header scalars and
fields, in order; checked against the C++ side's numbering when the bridge loads), the C++
side reads it through a typed view (``Slots`` in ``adaptrack/controller.hpp``).

Applies to :class:`~adaptrack.control.SlotineLi` with the plain gradient law (scalar,
diagonal or full :math:`\Gamma`), no robust modification, no saturation awareness, and any
parameterization (column selection or general basis; Coulomb / armature columns), in three
loops (run by :mod:`adaptrack.engines.native_`): the ideal continuous RK4 loop, the sampled
loop (zero-order hold, Euler adaptation; with noise and saturation), and the 1-DOF closed form
(:mod:`adaptrack.engines.scalar`, no Pinocchio call per step). The same workspace and plans
also serve the general loop of :mod:`adaptrack.engines.compiled_laws` (the
composite and physically consistent laws, the robust modifications, saturation awareness, the
continuous realistic plant; the law's internal states ride after the estimates,
``WorkspaceDims(..., n_internal)``). The Pinocchio plans:

* ``body``: one whole body adapted (payload-only): per stage 2 ``rnea`` + 2
  ``jointBodyRegressor`` + 1 ``computeJointJacobian`` on a model carrying the known inertias
  (see :class:`~adaptrack.model.regressor.BodyRegressor`);
* ``regressor``: 2 ``computeJointTorqueRegressor`` (everything else);
* ``known``: :class:`~adaptrack.control.FixedModel` (nothing adapted): 2 ``rnea`` on
  its fixed model, in the continuous loop.
"""

from __future__ import annotations

import math
import weakref

import numpy as np

from adaptrack.engines.compiled_layout import Plan, Workspace, WorkspaceDims

__all__ = ["CompiledGradient", "chunk_plan", "drive_chunks", "refusal", "workspace_for"]


def refusal(controller) -> str | None:
    """Why ``controller`` cannot run on the compiled loops (``None``: it can), from its declaration.

    The loops hold the Slotine–Li controller with the plain gradient law (no robust
    modification, no saturation awareness, no law states), and the fixed-model controller
    (Slotine–Li frozen) on one model without Coulomb friction.
    """
    declared = controller.declaration
    if declared.form == "fixed_model":
        if controller.dynamics.coulomb is not None:
            return "a fixed model with a Coulomb friction term (not in the compiled kernels)"
        if controller.phase_scheduled:
            return "a model per payload phase (model: true) has no compiled plan"
        return None
    if declared.form != "slotine_li":
        return f"controller '{declared.form}' has no compiled plan"
    law = declared.law
    if law.form != "gradient":
        return f"law '{law.name}' ({law.form}) has no compiled plan"
    if declared.modifications:
        return f"{', '.join(declared.modifications)} not in the compiled kernels"
    return None


_WORKSPACES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def workspace_for(controller) -> CompiledGradient:
    """The compiled workspace of ``controller`` (built on first use, then kept with the controller)."""
    workspace = _WORKSPACES.get(controller)
    if workspace is None:
        workspace = _WORKSPACES[controller] = CompiledGradient(controller)
    return workspace


def chunk_plan(steps: int, size: int, control_steps: int = 1):
    """The drivers' chunks: ``(base, start, stop)``, each a window of views from row ``base``.

    The loops take views ``states[base:]``, ``torques[base:]`` (and ``commands``, noise rows
    from ``base // control_steps``) and a desired table from grid point ``base``, and run the
    *local* steps ``start .. stop - 1`` (absolute ``base + start ..``). The first chunk has
    ``base = start = 0``; every later one starts at local step 1, so its first kernel call
    closes the previous chunk's last step (which reads no desired row) and opens its own.
    ``base`` is a multiple of ``control_steps``, so control instants and noise rows fall on
    the same local indices as absolute ones. Together the chunks cover steps ``0 .. steps - 1``.
    """
    size = max(control_steps, size // control_steps * control_steps)
    base = 0
    while True:
        start = 0 if base == 0 else 1
        stop = min(size + 1, steps - base)
        if stop <= start:
            return
        yield base, start, stop
        base += size


def drive_chunks(loop, desired, n: int, chunk: int, control_steps: int, progress=None) -> int:
    """Run ``n - 1`` steps as ``loop(table, base, start, stop)`` calls, one per chunk of :func:`chunk_plan`.

    ``desired(base, stop)`` gives each chunk's table; with ``progress`` the chunks are cut to about
    50 over the run and ``progress(done, n - 1)`` is called after each. A last call closes the
    final step (it reads no desired row). Returns ``-1``, or the step whose update left the bound.
    """
    if progress is not None:  # about 50 reports over the run
        chunk = min(chunk, max(control_steps, (n - 1) // 50))
    table = None
    for base, start, stop in chunk_plan(n - 1, chunk, control_steps):
        table = desired(base, base + stop)
        bad = loop(table, base, start, stop)
        if bad >= 0:
            return base + bad
        if progress is not None:
            progress(base + stop - 1, n - 1)
    return loop(table, 0, n - 1, n)


def _workspace(dims: WorkspaceDims, gains) -> Workspace:
    """A zeroed workspace with its offsets and gains (the header scalars 0 until set)."""
    w = Workspace(dims)
    w.lam[:] = np.reshape(gains.Lambda, w.lam.shape)
    w.kd[:] = np.reshape(gains.K_D, w.kd.shape)
    return w


class CompiledGradient:
    """The compiled evaluation of one :class:`~adaptrack.control.SlotineLi` (gradient law).

    Owns the workspace (:attr:`ws`, a :class:`~adaptrack.engines.compiled_layout.Workspace`) and
    the Pinocchio call plan; :meth:`bind_plant` and the RK4 entries (:meth:`run_rk4`,
    :meth:`run_sampled`) serve the ``native`` engine.
    """

    ws: Workspace
    plan: Plan

    joint: int | None  # the body plan's one joint, else None

    def __init__(self, controller):
        if controller.declaration.form == "fixed_model":
            self._init_known(controller)
        else:
            self._init_adaptive(controller)
        self.x = self.ws.x

    def _init_known(self, controller) -> None:
        """Computed torque: no adapted parameter; the fixed model's damping as the known term."""
        dyn = controller.dynamics
        nv = dyn.nv
        w = _workspace(WorkspaceDims(nv, 0, 0, 0, 0), controller.gains)
        w.nv, w.p, w.f, w.nin, w.plan = nv, 0, 0, 0, Plan.KNOWN
        w.bkn[:] = dyn.damping
        self.ws, self.plan, self.nv, self.p = w, Plan.KNOWN, nv, 0
        self.model, self.data, self.joint = dyn.model, dyn.data, None

    def _init_adaptive(self, controller) -> None:
        from adaptrack.model.regressor import BodyRegressor

        param = controller.parameterization
        space = param.space
        dyn = controller.dynamics
        nv, p = dyn.nv, param.size
        gamma = controller.declaration.law.gain
        if gamma is None:  # a law without a constant gain (the general loop's, compiled_laws): unused here
            gamma = np.eye(p)
        gamma_full = np.count_nonzero(gamma - np.diag(np.diag(gamma))) != 0
        bodies = BodyRegressor.for_parameterization(dyn.model, param)
        if bodies is not None and len(bodies.joints) != 1:
            bodies = None
        if bodies is not None:
            plan, selection = Plan.BODY, 0
        elif param.columns is not None:
            plan, selection = Plan.COLUMNS, p
        else:
            plan, selection = Plan.BASIS, space.size * p
        dims = WorkspaceDims(
            nv, p, space.size, selection, p * p if gamma_full else p, controller.declaration.law.internal_states
        )
        w = _workspace(dims, controller.gains)
        w.nv, w.p, w.f, w.nin, w.plan = nv, p, space.size, space.n_inertial, plan
        w.gamma_full = gamma_full
        w.coul_eps = space.coulomb_epsilon if space.coulomb else 0.0
        w.armature = space.armature
        w.gam[:] = gamma.reshape(-1) if gamma_full else -np.diag(gamma)
        w.known[:] = param.known
        if plan == Plan.COLUMNS:
            w.sel[:] = param.columns
        elif plan == Plan.BASIS:
            w.sel[:] = param.basis.reshape(-1)
        if bodies is not None:  # plan == Plan.BODY
            w.bkn[:] = bodies.viscous
        self.ws, self.plan = w, plan
        self.nv, self.p = nv, p
        if bodies is not None:  # plan == Plan.BODY
            self.model, self.data, self.joint = bodies.model, bodies.data, bodies.joints[0]
        else:
            self.model, self.data, self.joint = dyn.model, dyn.data, None

    # -- the simulation's continuous RK4 loop --------------------------------------------------------

    def bind_plant(self, dt: float, damping: np.ndarray, coulomb: np.ndarray | None, epsilon: float) -> None:
        """Set the step and the plant's joint friction (the same in every payload phase)."""
        w = self.ws
        w.dt = dt
        w.bpl[:] = damping
        if coulomb is not None and np.any(coulomb != 0.0):
            w.fcpl[:] = coulomb
            w.plant_eps = epsilon
        else:
            w.fcpl[:] = 0.0
            w.plant_eps = 0.0

    def run_rk4(self, bridge, x0, desired, states, torques, phases, progress=None, chunk=4096) -> int:
        """Integrate ``states.shape[0] - 1`` RK4 steps from ``x0``; logs into ``states``, ``torques``.

        Args:
            bridge: The loaded native bridge (:func:`adaptrack.engines.native.bridge`), whose
                C++ loop runs each chunk.
            x0: Initial state [q, dq, phi_hat].
            desired: ``desired(base, stop)``: the desired motion from grid point ``base`` to
                ``stop`` (inclusive), shape (2 (stop - base) + 1, 3 nv): grid point base + i
                at row 2i, the midpoint of step base + i at row 2i + 1, each row
                [q_d, dq_d, ddq_d] (:meth:`~adaptrack.engines.base.Problem.desired_table`).
                Asked for one chunk at a time (:func:`chunk_plan`).
            states, torques: Logs, shapes (n, 2 nv + p) and (n, nv); row 0 of ``states`` is set.
            phases: ``[(first step, plant model, plant data), ...]``, sorted, from step 0.
            progress: ``progress(k, total)`` now and then.
            chunk: Steps per chunk of desired motion.

        Returns:
            ``-1`` when every step stayed finite, else the step k whose update was not finite.
        """
        self.x[:] = x0
        return self._run_native(bridge, "rk4", desired, states, torques, phases, progress, chunk=chunk)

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
        """The sampled loop: control every ``control_steps`` steps (ZOH, Euler adaptation), plant RK4.

        Args:
            bridge, x0, desired, states, torques, phases, progress, chunk: As for :meth:`run_rk4` (the
                midpoint rows of the desired motion are not read).
            commands: Log of the commanded torque, shape (n, nv).
            control_steps: Steps dt per control period.
            noise: ``(q, dq, tau factor)`` per control sample, each (samples, nv) or ``None``.

        Returns:
            ``-1`` when the run stayed within the bound, else the step k whose update left it.
        """
        if self.plan == Plan.KNOWN:
            raise ValueError("the compiled sampled loop is for the adaptive controller (see Simulation)")
        empty = np.zeros((0, self.nv))
        noise_q, noise_dq, noise_tau = (empty if a is None else np.ascontiguousarray(a, dtype=float) for a in noise)
        self.x[:] = x0
        return self._run_native(
            bridge,
            "sampled",
            desired,
            states,
            torques,
            phases,
            progress,
            (commands, noise_q, noise_dq, noise_tau),
            control_steps,
            chunk,
        )

    def _run_native(
        self, bridge, kind, desired, states, torques, phases, progress, sampled=(), control_steps=1, chunk=4096
    ) -> int:
        """``run_rk4`` / ``run_sampled`` as the bridge's C++ loops, one call per chunk (``_native.cpp``).

        Each chunk of :func:`chunk_plan` is one call of the loop on views from row ``base``
        (states, torques, commands, noise rows from ``base // control_steps``, the phase
        switches shifted by ``-base``), over its local steps ``start .. stop - 1``; the last
        ABA result (``ddq``) and the workspace carry from one call to the next.
        """
        robot = bridge.models([(self.model, self.data)])
        plants = bridge.models([(m, d) for _, m, d in phases])
        switches = np.array([first for first, _, _ in phases], dtype=np.int64)
        joint = -1 if self.joint is None else int(self.joint)
        ddq = np.zeros(self.nv)
        if kind == "rk4":

            def loop(table, base, start, stop):
                return bridge.rk4(
                    self.ws.array,
                    table,
                    states[base:],
                    torques[base:],
                    robot,
                    plants,
                    switches - base,
                    joint,
                    ddq,
                    start,
                    stop,
                )
        else:
            commands, noise_q, noise_dq, noise_tau = sampled

            def loop(table, base, start, stop):
                i0 = base // control_steps
                noise = (noise_q[i0:], noise_dq[i0:], noise_tau[i0:])
                return bridge.sampled(
                    self.ws.array,
                    table,
                    states[base:],
                    torques[base:],
                    commands[base:],
                    noise,
                    robot,
                    plants,
                    switches - base,
                    joint,
                    control_steps,
                    ddq,
                    start,
                    stop,
                )

        return drive_chunks(loop, desired, states.shape[0], chunk, control_steps, progress)

    def bind_sampled(self, period: float, limits: np.ndarray | None, bound: float | None) -> None:
        """Control period, torque limits of the saturated plant (or ``None``) and divergence bound."""
        w = self.ws
        w.period = period
        w.saturation = limits is not None
        if limits is not None:
            w.lim[:] = limits
        w.bound = math.nan if bound is None else bound  # (NumPy's float of None, as before)
