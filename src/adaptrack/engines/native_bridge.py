"""The loaded native bridge: ``_native.cpp``'s C functions through ctypes.

:mod:`adaptrack.engines.native` builds, verifies and loads the library; :class:`Bridge` is what it
loads: the C++ addresses behind ``pinocchio.Model`` / ``pinocchio.Data`` objects, and the
C++ loops of the ``native`` engine (:mod:`adaptrack.engines.native_`) on the workspace of
:class:`~adaptrack.engines.compiled.CompiledGradient`.
"""

from __future__ import annotations

import ctypes
from pathlib import Path
from typing import Any

import numpy as np

from adaptrack.engines import compiled_layout
from adaptrack.errors import AdaptrackError

__all__ = ["Bridge", "NativeUnavailable"]


class NativeUnavailable(AdaptrackError):
    """The native bridge cannot be built or loaded here (the message says why)."""


_DTYPES = {"f": np.dtype(np.float64), "i": np.dtype(np.int64), "u": np.dtype(np.uintp)}


def _ptr(array: np.ndarray, kind: str = "f") -> int:
    """The address of ``array``'s data, refused unless C-contiguous of the dtype the C side reads.

    The loops write through these addresses with no bounds or type check of their own, so a
    strided view or a float32 array must never reach them.
    """
    if array.dtype != _DTYPES[kind] or not array.flags.c_contiguous:
        raise ValueError(
            f"the native loops take C-contiguous {_DTYPES[kind]} arrays, got {array.dtype} "
            f"{'contiguous' if array.flags.c_contiguous else 'strided'} of shape {array.shape}"
        )
    return array.ctypes.data


#: The numbering ``adaptrack_layout`` reports, by name (``_native.cpp``'s ``enum Header`` / ``enum Field``, in
#: its order): the header scalars and the fields of :class:`~adaptrack.engines.compiled_layout.Workspace`.
_LAYOUT_NAMES = (
    "nv p f nin plan gamma_full coul_eps armature plant_eps dt period saturation bound "
    "x xs k e de dq s dqr ddqr v1 v2 tau tau0 eff lam kd gam known sel bpl fcpl th g js bkn as mq mdq tapp pend rate "
    "lim"
).split()
#: The same for ``adaptrack_law_layout`` and :class:`~adaptrack.engines.compiled_layout.LawWorkspace`
#: (``adaptrack/general_loop.hpp``'s enums).
_LAW_LAYOUT_NAMES = (
    "law gamma_full sigma deadzone bounds sat_aware nb nvisc vgamma vlog ni lf forget kbound selection "
    "yp tk sl g t1 t2 gamma center lower upper satlim tcmd0 tapp0 bidx bgam vidx eb pinv m yf baug ypm ybm ypa yba "
    "w eps r psym pw csel tlaw pend rate sup grav"
).split()


def _expected(spec: compiled_layout.WorkspaceSpec, names: list[str]) -> tuple[int, ...]:
    """What the library should report for ``spec``: each name's header slot in the declaration, the header, the codes.

    A name the declaration lacks maps to -1 (never a slot), so the check fails rather than raising.
    """

    def slot(name: str) -> int:
        try:
            return spec.slot(name)
        except KeyError:
            return -1

    return (*(slot(name) for name in names), spec.header, *spec.codes)


def _layout() -> tuple[int, ...]:
    """The workspace layout as ``adaptrack_layout`` should report it: header slots, field slots, HEADER, plans."""
    return _expected(compiled_layout.Workspace.spec, _LAYOUT_NAMES)


def _law_layout() -> tuple[int, ...]:
    """The law workspace layout as ``adaptrack_law_layout`` should report it: slots, LAW_HEADER, law codes."""
    return _expected(compiled_layout.LawWorkspace.spec, _LAW_LAYOUT_NAMES)


class Bridge:
    """The loaded bridge (ctypes): object addresses, the Pinocchio calls, and the C++ loops.

    The loops run without the GIL (a ``ctypes.CDLL`` handle); the address calls, which read
    Python objects, hold it (a ``ctypes.PyDLL`` handle on the same library). Each loop takes
    the workspace of :class:`~adaptrack.engines.compiled.CompiledGradient` and the run's arrays
    (C-contiguous float64) by address; see ``_native.cpp`` for what each does.
    """

    _general_loop: Any
    _rk4_loop: Any  # the loops' ctypes functions, set from ``signatures`` in __init__
    _sampled_loop: Any
    _scalar_loop: Any

    def __init__(self, path: Path):
        self.path = path
        self._lib = ctypes.PyDLL(str(path))  # PyDLL: the address calls need the GIL held
        loops = ctypes.CDLL(str(path))  # CDLL: the loops release it
        for name in ("adaptrack_model_address", "adaptrack_data_address"):
            fn = getattr(self._lib, name)
            fn.restype, fn.argtypes = ctypes.c_void_p, [ctypes.py_object]
        self._lib.adaptrack_model_sizes.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int64)]
        expected = _layout()
        layout = (ctypes.c_int64 * 64)()
        self._lib.adaptrack_layout.restype = ctypes.c_int64
        count = self._lib.adaptrack_layout(layout)
        if tuple(layout[:count]) != expected:
            raise NativeUnavailable(
                f"{path} reads another workspace layout than adaptrack.engines.compiled_layout's; "
                "rebuild it with `adaptrack native --build`"
            )
        law_layout = (ctypes.c_int64 * 64)()
        self._lib.adaptrack_law_layout.restype = ctypes.c_int64
        count = self._lib.adaptrack_law_layout(law_layout)
        if tuple(law_layout[:count]) != _law_layout():
            raise NativeUnavailable(
                f"{path} reads another law workspace layout than "
                "adaptrack.engines.compiled_layout's; "
                "rebuild it with `adaptrack native --build`"
            )
        p, i = ctypes.c_void_p, ctypes.c_int64
        signatures = {
            "general_loop": [p, p, p, i, p, i, i, p, p, p, p, p, p, p, p, i, i, p, i, p, i, i],
            "rk4_loop": [p, p, i, p, i, i, p, p, p, p, i, i, p, i, i],
            "sampled_loop": [p, p, i, p, i, i, p, p, p, p, p, p, p, p, i, i, i, p, i, i],
            "scalar_loop": [p, p, i, p, p, p, i, p, p, i, p, p, i, i],
        }
        for name, argtypes in signatures.items():
            fn = getattr(loops, f"adaptrack_{name}")
            fn.restype, fn.argtypes = i, argtypes
            setattr(self, f"_{name}", fn)
        self._floor_loop = loops.adaptrack_floor_loop
        self._floor_loop.restype, self._floor_loop.argtypes = None, [p, p, i, i, p, p, p, i, i, i]
        self._frame_positions = loops.adaptrack_frame_positions
        self._frame_positions.restype, self._frame_positions.argtypes = None, [p, p, p, i, i, p]
        self._sampler_new = loops.adaptrack_sampler_new
        self._sampler_new.restype, self._sampler_new.argtypes = p, [p, i, i]
        self._sampler_free = loops.adaptrack_sampler_free
        self._sampler_free.restype, self._sampler_free.argtypes = None, [p]
        #: ``adaptrack_sample`` itself, for a caller that keeps its arrays' addresses (the stepped
        #: loop's hot path, :mod:`adaptrack.engines.native_step`): (ws, sampler, q, dq, desired,
        #: period, phi, tau) as addresses and a float; returns the code of :meth:`sample`.
        self.sample_at = loops.adaptrack_sample
        self.sample_at.restype, self.sample_at.argtypes = i, [p, p, p, p, p, ctypes.c_double, p, p]
        d = ctypes.c_double
        self._stepped_loop = loops.adaptrack_stepped_loop
        self._stepped_loop.restype = i
        self._stepped_loop.argtypes = [p, p, p, p, i, p, i, i, p, p, p, p, p, i, i, d, d, p, p, p, p, p, i, i, p]

    def address(self, model, data) -> tuple[int, int]:
        """The C++ addresses behind a ``pinocchio.Model`` and its ``pinocchio.Data``, checked."""
        m = self._lib.adaptrack_model_address(model)
        d = self._lib.adaptrack_data_address(data)
        if not m or not d:
            raise NativeUnavailable("not a pinocchio.Model / pinocchio.Data of the Pinocchio this bridge was built for")
        sizes = (ctypes.c_int64 * 3)()
        self._lib.adaptrack_model_sizes(m, sizes)
        if tuple(sizes) != (model.nq, model.nv, model.njoints):
            raise NativeUnavailable(
                f"the bridge reads the model as (nq, nv, njoints) = {tuple(sizes)}, "
                f"Python as {(model.nq, model.nv, model.njoints)}: built for another Pinocchio"
            )
        return m, d

    def models(self, pairs) -> np.ndarray:
        """``[(model, data), ...]`` as the (len, 2) array of their C++ addresses the loops take.

        Only the addresses: the caller keeps the Python objects alive while a loop uses them.

        Raises:
            NativeUnavailable: A model whose configuration is not its velocity's size (the
                loops keep q and q̇ as nv entries each; the toolkit's arms all have nq = nv).
        """
        for m, _ in pairs:
            if m.nq != m.nv:
                raise NativeUnavailable(f"the native loops need nq = nv, this model has nq = {m.nq}, nv = {m.nv}")
        return np.array([self.address(m, d) for m, d in pairs], dtype=np.uintp).reshape(-1, 2)

    def rk4(self, ws, table, states, torques, robot, plants, switches, joint, ddq, start, stop) -> int:
        """Steps ``start .. stop - 1`` of the continuous RK4 loop (``adaptrack_rk4_loop``).

        Args:
            ws: The workspace (its header says the plan and sizes).
            table: Desired motion rows, shape (2 n - 1, 3 nv) (see :meth:`CompiledGradient.run_rk4`).
            states, torques: The logs, shapes (n, 2 nv + p), (n, nv).
            robot: The controller's (model, data) addresses, shape (1, 2) (:meth:`models`).
            plants: The plant's per payload phase, shape (phases, 2).
            switches: First step of each phase, int64, shape (phases,).
            joint: The adapted body's joint (body plan), else -1.
            ddq: The last ABA result, shape (nv,), kept across calls.
            start, stop: Steps; ``stop = n`` closes the last step.

        Returns:
            ``-1``, or ``k - 1`` for the first step ``k`` whose closing was not finite.
        """
        return self._rk4_loop(
            _ptr(ws),
            _ptr(table),
            table.shape[1],
            _ptr(states),
            states.shape[0],
            states.shape[1],
            _ptr(torques),
            _ptr(robot, "u"),
            _ptr(plants, "u"),
            _ptr(switches, "i"),
            switches.size,
            joint,
            _ptr(ddq),
            start,
            stop,
        )

    def sampled(
        self,
        ws,
        table,
        states,
        torques,
        commands,
        noise,
        robot,
        plants,
        switches,
        joint,
        control_steps,
        ddq,
        start,
        stop,
    ) -> int:
        """Steps ``start .. stop - 1`` of the sampled loop (``adaptrack_sampled_loop``).

        Args:
            commands: Log of the commanded torque, shape (n, nv).
            noise: ``(q, dq, tau factor)`` per control sample, each (samples, nv) or ``None``.
            control_steps: Steps per control period.
            ws, table, states, torques, robot, plants, switches, joint, ddq, start, stop: As
                for :meth:`rk4`.

        Returns:
            ``-1``, or ``k - 1`` for the first step ``k`` whose closing left the bound.
        """
        noise_q, noise_dq, noise_tau = (None if a is None or a.shape[0] == 0 else _ptr(a) for a in noise)
        return self._sampled_loop(
            _ptr(ws),
            _ptr(table),
            table.shape[1],
            _ptr(states),
            states.shape[0],
            states.shape[1],
            _ptr(torques),
            _ptr(commands),
            noise_q,
            noise_dq,
            noise_tau,
            _ptr(robot, "u"),
            _ptr(plants, "u"),
            _ptr(switches, "i"),
            switches.size,
            joint,
            control_steps,
            _ptr(ddq),
            start,
            stop,
        )

    def general(
        self,
        ws,
        lw,
        table,
        states,
        torques,
        commands,
        noise,
        robot,
        plants,
        switches,
        joint,
        momentum,
        control_steps,
        ddq,
        start,
        stop,
    ) -> int:
        """Steps ``start .. stop - 1`` of the general loop (``adaptrack_general_loop``, adaptrack/general_loop.hpp).

        Args:
            ws, lw: The workspace and the law workspace of :class:`~adaptrack.engines.compiled_laws.GeneralLoop`.
            commands: Log of the commanded torque, shape (n, nv) (``torques``: the applied one).
            noise: ``(q, dq, tau factor)``, each (rows, nv) or ``None``: per step in the
                continuous mode, per control sample in the sampled one.
            momentum: The composite law's (model, data) addresses, shape (1, 2), or ``None``.
            control_steps: Steps per control period (sampled mode), or 0 (continuous mode).
            table, states, torques, robot, plants, switches, joint, ddq, start, stop: As for :meth:`rk4`.

        Returns:
            ``-1``, or ``k - 1`` for the first step ``k`` whose closing was not finite or left the bound.
        """
        noise_q, noise_dq, noise_tau = (None if a is None or a.shape[0] == 0 else _ptr(a) for a in noise)
        return self._general_loop(
            _ptr(ws),
            _ptr(lw),
            _ptr(table),
            table.shape[1],
            _ptr(states),
            states.shape[0],
            states.shape[1],
            _ptr(torques),
            _ptr(commands),
            noise_q,
            noise_dq,
            noise_tau,
            _ptr(robot, "u"),
            _ptr(plants, "u"),
            _ptr(switches, "i"),
            switches.size,
            joint,
            None if momentum is None else _ptr(momentum, "u"),
            control_steps,
            _ptr(ddq),
            start,
            stop,
        )

    def scalar(self, x, rows, known, plants, switches, gains, desired, states, taus, start, stop) -> int:
        """Steps ``start .. stop - 1`` of the 1-DOF closed form (:mod:`adaptrack.engines.scalar`).

        The arguments are :meth:`ScalarModel.run <adaptrack.engines.scalar.ScalarModel.run>`'s arrays
        (float64, int64 ``switches``).
        Returns the first non-finite step, or ``-1``.
        """
        return self._scalar_loop(
            _ptr(x),
            _ptr(rows),
            rows.shape[1],
            _ptr(known),
            _ptr(plants),
            _ptr(switches, "i"),
            switches.size,
            _ptr(gains),
            _ptr(desired),
            desired.shape[1],
            _ptr(states),
            _ptr(taus),
            start,
            stop,
        )

    def sampler(self, robot: np.ndarray, plan: int, joint: int) -> int:
        """A controller's Pinocchio plan for :meth:`sample` (``adaptrack_sampler_new``): its handle.

        Args:
            robot: The controller's (model, data) addresses, shape (1, 2) (:meth:`models`); the
                caller keeps the Python objects alive while the handle is used.
            plan: The workspace's ``PLAN_*``; ``joint`` the body plan's joint (or -1).

        Returns:
            The handle (free it with :meth:`free_sampler`).
        """
        handle = self._sampler_new(_ptr(robot, "u"), plan, joint)
        if not handle:
            raise NativeUnavailable("adaptrack_sampler_new returned no plan")
        return int(handle)

    def free_sampler(self, handle: int) -> None:
        """Free a handle of :meth:`sampler`."""
        self._sampler_free(handle)

    def sample(self, ws, sampler: int, q, dq, desired, period: float, phi, tau) -> int:
        """One control sample on the workspace (``adaptrack_sample``): ``tau``, ``phi`` advanced by Euler.

        Args:
            ws: The workspace of :class:`~adaptrack.engines.compiled.CompiledGradient`.
            sampler: A handle of :meth:`sampler` on the workspace's plan.
            q, dq: The measured state, shape (nv,).
            desired: ``[q_d, dq_d, ddq_d]``, shape (3 nv,).
            period: :math:`T_c` [s] of the Euler update.
            phi: The estimates, shape (p,), advanced in place (unless the code is not 0).
            tau: Out: the commanded torque, shape (nv,).

        Returns:
            0; 1 (``q`` or ``dq`` not finite), 2 (the torque not finite), 3 (the new estimates
            not finite): ``phi`` unchanged.
        """
        return self.sample_at(_ptr(ws), sampler, _ptr(q), _ptr(dq), _ptr(desired), period, _ptr(phi), _ptr(tau))

    def stepped(
        self,
        ws,
        sampler: int,
        io: np.ndarray,
        table: np.ndarray,
        first: int,
        logs: tuple[np.ndarray, np.ndarray, np.ndarray],
        noise,
        control_steps: int,
        substeps: int,
        period: float,
        bound: float,
        carried: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        start: int,
        stop: int,
    ) -> tuple[int, int]:
        """Steps ``start .. stop - 1`` of the stepped loop in C++ (``adaptrack_stepped_loop``, one payload phase).

        Args:
            ws, sampler: The workspace and a handle of :meth:`sampler`.
            io: The plant's 10 addresses (``_native.cpp``), dtype uintp.
            table: Desired rows ``[q_d, dq_d, ddq_d]`` of the samples from grid step ``first``.
            logs: ``(states, torques, commands)``, shapes (n, 2 nv + p), (n, nv), (n, nv).
            noise: ``(q, dq, tau factor)`` per control sample, each (samples, nv) or ``None``.
            carried: ``(phi, held, tau_cmd, tau_app, timing)``, kept across calls.

        Returns:
            ``(status, step)``: status -1 (done), ``k`` (left the bound after step k) or
            ``-2 - code`` (a sample's error code of :meth:`sample`, at ``step``).
        """
        states, torques, commands = logs
        noise_q, noise_dq, noise_tau = (None if a is None else _ptr(a) for a in noise)
        phi, held, tau_cmd, tau_app, timing = carried
        failed = np.zeros(1, dtype=np.int64)
        status = self._stepped_loop(
            _ptr(ws),
            sampler,
            _ptr(io, "u"),
            _ptr(table),
            first,
            _ptr(states),
            states.shape[0],
            states.shape[1],
            _ptr(torques),
            _ptr(commands),
            noise_q,
            noise_dq,
            noise_tau,
            control_steps,
            substeps,
            period,
            bound,
            _ptr(phi),
            _ptr(held),
            _ptr(tau_cmd),
            _ptr(tau_app),
            _ptr(timing),
            start,
            stop,
            _ptr(failed, "i"),
        )
        return int(status), int(failed[0])

    def floor(self, robot, plant, plan, joint, q, v, a, controller_stages, stages) -> None:
        """The Pinocchio calls of ``q.shape[0]`` steps alone (benchmarks/bench.py's floor).

        Args:
            robot, plant: (model, data) addresses, shape (1, 2) each (:meth:`models`).
            plan: The workspace's plan (:class:`~adaptrack.engines.compiled_layout.Plan`); ``joint`` its body (or -1).
            q, v, a: Rows of arguments, shapes (count, nq), (count, nv), (count, nv).
            controller_stages, stages: The plan's calls and ABA's per step.
        """
        self._floor_loop(
            _ptr(robot, "u"),
            _ptr(plant, "u"),
            plan,
            joint,
            _ptr(q),
            _ptr(v),
            _ptr(a),
            q.shape[0],
            controller_stages,
            stages,
        )

    def frame_positions(self, model, data, q: np.ndarray, frame: int) -> np.ndarray:
        """World position of frame ``frame`` at each row of ``q`` (forward kinematics), shape (rows, 3).

        Args:
            model, data: A ``pinocchio.Model`` with nq = nv and its ``pinocchio.Data`` (used as scratch).
            q: Configurations, shape (rows, nq); converted to C-contiguous float64.
            frame: The frame's index in ``model``.
        """
        ((m, d),) = self.models([(model, data)])
        if not 0 <= frame < model.nframes:
            raise NativeUnavailable(f"frame index {frame} out of range (the model has {model.nframes} frames)")
        q = np.ascontiguousarray(q, dtype=np.float64).reshape(-1, model.nq)
        out = np.empty((q.shape[0], 3))
        self._frame_positions(int(m), int(d), _ptr(q), q.shape[0], int(frame), _ptr(out))
        return out
