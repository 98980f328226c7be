r"""Simulation results: arrays, metrics and export.

A :class:`Result` holds the logged signals of one run (one row per time sample) and computes
its metrics; :meth:`Result.to_csv` writes them atomically (:mod:`adaptrack.io.atomic`). What a
run logs is held once (the
state and torque arrays of the loop, no copies); what follows from it (desired motion, errors,
the truth per sample) is computed on access (:mod:`adaptrack.sim.signals`), and the metrics and
files read it a block of rows at a time.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adaptrack.io.atomic import atomic_write_by, atomic_write_bytes
from adaptrack.io.tables import csv_bytes
from adaptrack.sim import signals as run_signals

__all__ = [
    "HEADLINE_WINDOW",
    "RMSE_DEFINITION",
    "Diagnostics",
    "Metrics",
    "Result",
    "headline_window",
    "motion_amplitude",
]

#: The final window of the headline metric (``rmse_last5``) [s], for runs of at least twice its length.
HEADLINE_WINDOW = 5.0
#: How every RMSE of the toolkit averages (summary.json, the terminal, the report, docs).
RMSE_DEFINITION = (
    "RMSE = sqrt(mean over the samples k and the joints j of e_j(t_k)^2) [rad], e = q - q_d; "
    "the samples of the span (every logged step), every joint weighted alike"
)


def headline_window(duration: float) -> float:
    """The final window [s] of the headline metric: :data:`HEADLINE_WINDOW`, or half a run shorter than twice that.

    A 3 s run's "last 5 s" would silently be the whole run; its window is the last 1.5 s,
    and the metric is labelled so (``rmse_last1.5``); the half is rounded to 3 digits.
    """
    duration = float(duration)
    if duration >= 2 * HEADLINE_WINDOW:
        return HEADLINE_WINDOW
    return float(f"{duration / 2:.3g}")  # a run of 3 s logged to 2.9995 s (dt = 3.5 ms): 1.5 s


def motion_amplitude(q_d: np.ndarray) -> float:
    """The desired motion's amplitude [rad]: the largest half peak-to-peak over the joints, ``q_d`` shape (N, nv)."""
    q_d = np.asarray(q_d, dtype=float)
    if q_d.size == 0:
        return 0.0
    return float(np.max((np.max(q_d, axis=0) - np.min(q_d, axis=0)) / 2))


@dataclass(frozen=True)
class Metrics:
    """Tracking metrics of a run.

    Every RMSE is :data:`RMSE_DEFINITION`: the mean of :math:`e_j(t_k)^2` over the samples and
    the joints alike, then the square root.

    Attributes:
        rmse: Root-mean-square position error over all samples and joints [rad].
        rmse_per_joint: Per joint [rad], shape (nv,).
        rmse_last: Over the last ``window`` seconds [rad].
        rmse_last_per_joint: Per joint over the last window, shape (nv,).
        max_abs_error: Largest absolute position error [rad].
        window: Length of the final window [s].
    """

    rmse: float
    rmse_per_joint: np.ndarray
    rmse_last: float
    rmse_last_per_joint: np.ndarray
    max_abs_error: float
    window: float

    @property
    def last_key(self) -> str:
        """``rmse_last5`` (or ``rmse_last1.5`` for a 1.5 s window: labelled by its length)."""
        return f"rmse_last{self.window:g}"

    def as_dict(self, joint_names) -> dict:
        """JSON-ready dictionary (the final window's length under ``last_window``)."""
        return {
            "rmse": self.rmse,
            self.last_key: self.rmse_last,
            "last_window": self.window,
            "max_abs_error": self.max_abs_error,
            "rmse_per_joint": dict(zip(joint_names, map(float, self.rmse_per_joint))),
            f"{self.last_key}_per_joint": dict(zip(joint_names, map(float, self.rmse_last_per_joint))),
        }


@dataclass
class Diagnostics:
    r"""Post-hoc diagnostics of an adaptive run, on a coarser time grid (every 10 ms by default).

    Attributes:
        time: Sample times [s], shape (M,).
        window: Length :math:`T_w` [s] of the sliding excitation window.
        excitation_min_eig: :math:`\lambda_{\min}` of :math:`\int_{t-T_w}^t (YP)^T(YP)\,d\tau`
            (adapted regressor), shape (M,). Persistent excitation: bounded away from zero.
        excitation_cond: Its condition number (``inf`` when singular), shape (M,).
        identifiable_error: :math:`\|K\tilde\theta\|` (base parameters of the robot), (M,).
        excited_error: :math:`\|\Pi\tilde\theta\|` with :math:`\Pi` the projector on the row
            space of this run's stacked regressor (what the run could see), shape (M,).
        base_rank: Number of base parameters r.
        excited_rank: Rank of the run's stacked regressor.
        bodies: Adapted bodies of the physical-consistency check.
        pseudo_inertia_min_eig: Smallest eigenvalue of each adapted body's pseudo-inertia,
            shape (M, len(bodies)); < 0: the estimate is not a physical body (only bodies whose
            ten parameters are all estimated). ``None`` for the
            base parameterization (its full vector is a representative, not a body).
        information_matrix: :math:`F = \int_0^T (YP)^T K_D^{-1} (YP)\,dt` over the run, shape
            (p, p). With the closed loop settled (:math:`s \approx K_D^{-1} YP\tilde\phi`) the
            gradient law gives :math:`\dot{\tilde\phi} \approx -\Gamma (YP)^T K_D^{-1} (YP)
            \tilde\phi`, so the eigenvalues of :math:`\Gamma F / T` are the mean rates [1/s] at
            which combinations of the estimates converge (``None`` when not computed).
        physical_note: Why there is no physical-consistency check (``None`` when there is).
    """

    time: np.ndarray
    window: float
    excitation_min_eig: np.ndarray
    excitation_cond: np.ndarray
    identifiable_error: np.ndarray
    excited_error: np.ndarray
    base_rank: int
    excited_rank: int
    bodies: tuple[str, ...] = ()
    pseudo_inertia_min_eig: np.ndarray | None = None
    information_matrix: np.ndarray | None = None
    physical_note: str | None = None

    def summary(self) -> dict:
        """JSON-ready summary: final and extreme values."""

        def f(x):
            x = float(x)
            return x if np.isfinite(x) else None

        settled = self.time >= min(self.window, float(self.time[-1]))
        out = {
            "window": self.window,
            "excitation": {
                "min_eig_final": f(self.excitation_min_eig[-1]),
                "min_eig_min_after_window": f(np.min(self.excitation_min_eig[settled])),
                "cond_final": f(self.excitation_cond[-1]),
                "cond_max_after_window": f(np.max(self.excitation_cond[settled])),
            },
            "identifiable_error": {
                "base_rank": self.base_rank,
                "initial": f(self.identifiable_error[0]),
                "final": f(self.identifiable_error[-1]),
                "ratio": f(self.identifiable_error[-1] / self.identifiable_error[0])
                if self.identifiable_error[0] > 0
                else None,
            },
            "excited_error": {
                "rank": self.excited_rank,
                "initial": f(self.excited_error[0]),
                "final": f(self.excited_error[-1]),
            },
        }
        if self.pseudo_inertia_min_eig is not None:
            out["physical"] = {
                body: {
                    "min_eig_min": f(np.min(self.pseudo_inertia_min_eig[:, i])),
                    "min_eig_final": f(self.pseudo_inertia_min_eig[-1, i]),
                    "always_physical": bool(np.all(self.pseudo_inertia_min_eig[:, i] > 0)),
                }
                for i, body in enumerate(self.bodies)
            }
        else:
            out["physical"] = {"absent": self.physical_note or "no adapted body"}
        return out

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Header and data of ``diagnostics.csv``."""
        header = ["time", "excitation_min_eig", "excitation_cond", "identifiable_error", "excited_error"]
        blocks = [self.time, self.excitation_min_eig, self.excitation_cond, self.identifiable_error, self.excited_error]
        data = np.column_stack(blocks)
        if self.pseudo_inertia_min_eig is not None:
            header += [f"pseudo_inertia_min_eig_{b}" for b in self.bodies]
            data = np.hstack([data, self.pseudo_inertia_min_eig])
        return header, data

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write ``diagnostics.csv`` atomically (shortest round-trip floats; non-finite: empty)."""
        header, data = self.columns()
        atomic_write_bytes(path, csv_bytes(header, np.where(np.isfinite(data), data, np.nan)))


def _rows(values, start: int, stop: int) -> np.ndarray:
    """Rows ``start:stop`` of a logged array or a derived :class:`~adaptrack.sim.signals.Signal`, as an array."""
    return np.asarray(values[start:stop], dtype=float)


def _rmse_rows(values, start: int, stop: int) -> tuple[float, np.ndarray]:
    """RMS over every element and per column of rows ``start:stop`` (NaN when empty).

    The rows are computed once and squared in place: the same sums as ``np.mean(x**2)`` of a
    fresh array of those rows.
    """
    block = values[start:stop]  # a fresh C-ordered array, as ``e[mask]`` was (a derived signal's rows are new)
    block = np.array(block, dtype=float) if isinstance(values, np.ndarray) else np.ascontiguousarray(block, dtype=float)
    if block.shape[0] == 0:
        return float("nan"), np.full(block.shape[1], np.nan)
    squares = np.square(block, out=block)
    return float(np.sqrt(np.mean(squares))), np.sqrt(np.mean(squares, axis=0))


@dataclass
class Result:
    r"""Logged signals of one closed-loop run; row k is time ``time[k]``.

    Attributes:
        controller: Controller label.
        robot: Robot name.
        joint_names: Joint names, shape (nv,).
        parameter_names: Adapted parameter names, shape (p,) (empty for fixed controllers).
        time: Sample times [s], shape (N,).
        q, dq: Joint positions [rad] and velocities [rad/s], shape (N, nv) (views of the loop's
            logged state).
        q_d, dq_d: Desired positions and velocities, shape (N, nv).
        e: Position error :math:`q - q_d`, shape (N, nv).
        s: Filtered error :math:`\dot e + \Lambda e`, shape (N, nv).

            ``q_d``, ``dq_d``, ``e``, ``s`` and ``theta_true`` of a simulated run are
            :class:`~adaptrack.sim.signals.Signal` objects: array-likes computed from the logged
            state on access (``result.e[k]``, ``result.e[a:b]`` compute those rows;
            ``np.asarray(result.e)`` or any arithmetic the whole array, not kept), so a long
            run holds only its log.
        tau: Joint torques applied to the plant [N m], shape (N, nv) (after saturation and
            torque noise; equal to the commanded torque in the ideal case).
        theta_hat: Adapted estimates, shape (N, p), or ``None``.
        theta_true: True values of the adapted parameters (per sample: payloads change them),
            shape (N, p), or ``None``.
        V: Lyapunov function :math:`\tfrac12 s^TMs + \tfrac12\tilde\phi^T\Gamma^{-1}\tilde\phi`,
            shape (N,), when the truth lies in the controller's parameterization; else ``None``.
        phase: Index of the payload phase of each sample, shape (N,).
        event_times: Times at which the plant's payloads changed [s].
        completed: False when the run stopped early (diverged).
        wall_time: Wall-clock time of the run [s].
        tau_command: Torques commanded by the controller, shape (N, nv), when they may differ
            from the applied ones (saturation, torque noise, sampled mode); else ``None``.
        diagnostics: Post-hoc :class:`Diagnostics`, or ``None``.
        V_note: Why :attr:`V` is ``None`` (``None`` when it is computed).
        integration: The integration-accuracy estimate (:func:`adaptrack.sim.accuracy.integration_accuracy`),
            when the run was prepared from a scenario.
    """

    controller: str
    robot: str
    joint_names: tuple[str, ...]
    parameter_names: tuple[str, ...]
    time: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    e: np.ndarray
    s: np.ndarray
    tau: np.ndarray
    theta_hat: np.ndarray | None = None
    theta_true: np.ndarray | None = None
    V: np.ndarray | None = None
    phase: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    event_times: tuple[float, ...] = ()
    completed: bool = True
    wall_time: float = 0.0
    tau_command: np.ndarray | None = None
    diagnostics: Diagnostics | None = None
    V_note: str | None = None
    integration: dict | None = None

    def _between(self, t0: float, t1: float) -> tuple[int, int]:
        """Rows of the samples with ``t0 <= t < t1`` (the times increase: one contiguous range)."""
        return int(np.searchsorted(self.time, t0, "left")), int(np.searchsorted(self.time, t1, "left"))

    def metrics(self, window: float | None = None) -> Metrics:
        """Tracking metrics; the final window covers samples with ``t >= t_end - window``.

        Args:
            window: The final window [s] (default :func:`headline_window` of the run's length:
                5 s, or half a run shorter than 10 s).
        """
        n = self.time.size
        if window is None:
            window = headline_window(float(self.time[-1] - self.time[0]) if n else 0.0)
        rmse, per_joint = _rmse_rows(self.e, 0, n)
        first = int(np.searchsorted(self.time, self.time[-1] - window - 1e-9, "left")) if n else 0
        rmse_last, per_joint_last = _rmse_rows(self.e, first, n)
        max_abs = float("nan")
        if n and len(self.joint_names):
            max_abs = max(
                float(np.max(np.abs(_rows(self.e, a, a + run_signals.BLOCK_ROWS))))
                for a in range(0, n, run_signals.BLOCK_ROWS)
            )
        return Metrics(rmse, per_joint, rmse_last, per_joint_last, max_abs, window)

    def rmse_between(self, t0: float, t1: float) -> float:
        """RMSE [rad] of the samples with ``t0 <= t < t1``."""
        return _rmse_rows(self.e, *self._between(t0, t1))[0]

    def torque_rms_between(self, t0: float, t1: float) -> float:
        """RMS of the applied torque [N m] over every joint, samples with ``t0 <= t < t1`` (control effort)."""
        return _rmse_rows(self.tau, *self._between(t0, t1))[0]

    def effort(self) -> dict:
        """Control effort: RMS of the applied torque [N m], over all joints and per joint."""
        total, per_joint = _rmse_rows(self.tau, 0, self.time.size)
        return {"torque_rms": total, "torque_rms_per_joint": dict(zip(self.joint_names, map(float, per_joint)))}

    def recovery_times(self, threshold: float) -> list[dict]:
        r"""Recovery after each payload event: time until :math:`\|e\|` is back within ``threshold``, for good.

        ``threshold`` [rad] is the same for every controller of a scenario (a fraction of the
        desired motion's amplitude, or an absolute tolerance: :func:`recovery_threshold`), so
        the times rank the controllers. Recovered at the first instant after the event from
        which :math:`\|e\|` (the Euclidean norm over the joints) stays within the threshold to
        the end of the phase the event starts (the next event, or the end of the run); a
        controller never outside it after the event has recovered in 0 s, one that never gets
        back within it (or only at the phase's last sample) has not recovered.

        Returns:
            One entry per event reached: ``t_event``, ``t_phase_end`` [s], ``threshold`` [rad],
            ``level_before`` (RMS of :math:`\|e\|` over the second before the event) [rad],
            ``peak`` (largest :math:`\|e\|` in the phase) [rad], ``recovered`` and
            ``recovery_time`` [s] after the event (``None`` when not recovered).
        """
        if not self.time.size:
            return []
        n = self.time.size  # |e| per sample, a block of rows at a time (a norm per row: the same bits)
        norm = np.concatenate(
            [
                np.linalg.norm(_rows(self.e, a, a + run_signals.BLOCK_ROWS), axis=1)
                for a in range(0, n, run_signals.BLOCK_ROWS)
            ]
        )
        end = float(self.time[-1])
        events = [t for t in self.event_times if t <= end]
        out = []
        for i, t_event in enumerate(events):
            start = events[i - 1] if i else 0.0
            before = (self.time >= max(start, t_event - 1.0)) & (self.time < t_event)
            level = float(np.sqrt(np.mean(norm[before] ** 2))) if before.any() else None
            stop = events[i + 1] if i + 1 < len(events) else end + 1e-9
            after = np.flatnonzero((self.time >= t_event) & (self.time < stop))
            above = np.flatnonzero(norm[after] > threshold)
            entry: dict[str, Any] = {
                "t_event": t_event,
                "t_phase_end": min(stop, end),
                "threshold": float(threshold),
                "level_before": level,
                "peak": float(np.max(norm[after])) if after.size else None,
            }
            if above.size == 0:
                entry.update(recovered=True, recovery_time=0.0)
            elif above[-1] + 1 < after.size:
                entry.update(recovered=True, recovery_time=float(self.time[after[above[-1] + 1]] - t_event))
            else:
                entry.update(recovered=False, recovery_time=None)
            out.append(entry)
        return out

    def final_estimates(self) -> dict[str, float]:
        """Adapted parameter estimates at the last sample, by name."""
        if self.theta_hat is None:
            return {}
        return dict(zip(self.parameter_names, map(float, self.theta_hat[-1])))

    def table(self):
        """Header and rows of the CSV layout (see :meth:`to_csv`), the rows computed as they are read.

        Returns:
            ``(header, rows)``: ``rows`` is a :class:`~adaptrack.sim.signals.Table` (``len``,
            ``rows[a:b]``, ``rows[index]`` give arrays of those rows; ``np.asarray(rows)`` the
            whole table), what the CSV and Parquet writers read a chunk at a time.
        """
        from adaptrack.sim.signals import Table

        header = ["time"]
        columns = [lambda r: self.time[r][:, None]]
        for joint in self.joint_names:
            header += [f"q_{joint}", f"dq_{joint}", f"q_d_{joint}", f"e_{joint}", f"s_{joint}", f"tau_{joint}"]
        columns.append(lambda r: _joint_columns(self, r))
        if self.theta_hat is not None:
            header += [f"{name}_hat" for name in self.parameter_names]
            columns.append(lambda r: self.theta_hat[r])
        if self.tau_command is not None:
            header += [f"tau_cmd_{joint}" for joint in self.joint_names]
            columns.append(lambda r: self.tau_command[r])
        header.append("V")
        columns.append(lambda r: (self.V[r] if self.V is not None else np.full(_count(r), np.nan))[:, None])
        return header, Table(columns, self.time.size, len(header))

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Header and data of the CSV layout (see :meth:`to_csv`), the whole table as one array."""
        header, rows = self.table()
        return header, np.asarray(rows)

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write the trajectory CSV atomically.

        Columns: ``time``; per joint ``q_<j>, dq_<j>, q_d_<j>, e_<j>, s_<j>, tau_<j>`` (``tau``
        is the applied torque); then ``<parameter>_hat`` per adapted parameter; then, when the
        commanded torque may differ (saturation, torque noise, sampled mode), ``tau_cmd_<j>``
        per joint; then ``V`` (empty when not defined). Numbers are written with the fewest
        digits that read back as the same double (:func:`adaptrack.io.tables.csv_bytes`), so
        the file holds the logged values bit for bit and equal runs give byte-identical files.
        """
        from adaptrack.io.tables import write_table_file

        header, rows = self.table()
        atomic_write_by(path, lambda target: write_table_file(target, header, rows, "csv"))


def _count(rows) -> int:
    return rows.stop - rows.start if isinstance(rows, slice) else len(rows)


def _joint_columns(result: Result, rows) -> np.ndarray:
    """Per joint ``q, dq, q_d, e, s, tau`` at ``rows``, interleaved joint by joint, shape (rows, 6 nv)."""
    blocks = [
        np.asarray(result.q[rows]),
        np.asarray(result.dq[rows]),
        np.asarray(result.q_d[rows]),
        np.asarray(result.e[rows]),
        np.asarray(result.s[rows]),
        np.asarray(result.tau[rows]),
    ]
    nv = len(result.joint_names)
    out = np.empty((_count(rows), 6 * nv))
    for i, block in enumerate(blocks):
        out[:, i::6] = block
    return out
