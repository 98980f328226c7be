r"""Simulation results: arrays, metrics and export.

A :class:`Result` holds the logged signals of one run (one row per time sample) and computes
its metrics; :meth:`Result.to_csv` writes them atomically.
"""

from __future__ import annotations

import io
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Metrics", "Result", "atomic_write_bytes", "atomic_write_text"]


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    atomic_write_bytes(path, text.encode("utf-8"))


@dataclass(frozen=True)
class Metrics:
    """Tracking metrics of a run.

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

    def as_dict(self, joint_names) -> dict:
        """JSON-ready dictionary."""
        return {
            "rmse": self.rmse,
            "rmse_last5" if self.window == 5.0 else f"rmse_last{self.window:g}": self.rmse_last,
            "max_abs_error": self.max_abs_error,
            "rmse_per_joint": dict(zip(joint_names, map(float, self.rmse_per_joint))),
            "rmse_last5_per_joint" if self.window == 5.0 else "rmse_last_per_joint": dict(
                zip(joint_names, map(float, self.rmse_last_per_joint))
            ),
        }


def _rmse(e: np.ndarray) -> tuple[float, np.ndarray]:
    if e.shape[0] == 0:
        return float("nan"), np.full(e.shape[1], np.nan)
    return float(np.sqrt(np.mean(e**2))), np.sqrt(np.mean(e**2, axis=0))


@dataclass
class Result:
    """Logged signals of one closed-loop run; row k is time ``time[k]``.

    Attributes:
        controller: Controller label.
        robot: Robot name.
        joint_names: Joint names, shape (nv,).
        parameter_names: Adapted parameter names, shape (p,) (empty for fixed controllers).
        time: Sample times [s], shape (N,).
        q, dq: Joint positions [rad] and velocities [rad/s], shape (N, nv).
        q_d, dq_d: Desired positions and velocities, shape (N, nv).
        e: Position error :math:`q - q_d`, shape (N, nv).
        s: Filtered error :math:`\\dot e + \\Lambda e`, shape (N, nv).
        tau: Commanded joint torques [N m], shape (N, nv).
        theta_hat: Adapted estimates, shape (N, p), or ``None``.
        theta_true: True values of the adapted parameters (per sample: payloads change them),
            shape (N, p), or ``None``.
        V: Lyapunov function :math:`\\tfrac12 s^TMs + \\tfrac12\\tilde\\phi^T\\Gamma^{-1}\\tilde\\phi`,
            shape (N,), when the truth lies in the controller's parameterization; else ``None``.
        phase: Index of the payload phase of each sample, shape (N,).
        event_times: Times at which the plant's payloads changed [s].
        completed: False when the run stopped early (diverged).
        wall_time: Wall-clock time of the run [s].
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

    def metrics(self, window: float = 5.0) -> Metrics:
        """Tracking metrics; the final window covers samples with ``t >= t_end - window``."""
        rmse, per_joint = _rmse(self.e)
        if self.time.size:
            last = self.time >= self.time[-1] - window - 1e-9
        else:
            last = np.zeros(0, dtype=bool)
        rmse_last, per_joint_last = _rmse(self.e[last])
        max_abs = float(np.max(np.abs(self.e))) if self.e.size else float("nan")
        return Metrics(rmse, per_joint, rmse_last, per_joint_last, max_abs, window)

    def rmse_between(self, t0: float, t1: float) -> float:
        """RMSE [rad] of the samples with ``t0 <= t < t1``."""
        mask = (self.time >= t0) & (self.time < t1)
        return _rmse(self.e[mask])[0]

    def final_estimates(self) -> dict[str, float]:
        """Adapted parameter estimates at the last sample, by name."""
        if self.theta_hat is None:
            return {}
        return dict(zip(self.parameter_names, map(float, self.theta_hat[-1])))

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Header and data of the CSV layout (see :meth:`to_csv`)."""
        header = ["time"]
        blocks = [self.time[:, None]]
        for j, joint in enumerate(self.joint_names):
            header += [f"q_{joint}", f"dq_{joint}", f"q_d_{joint}", f"e_{joint}", f"s_{joint}", f"tau_{joint}"]
            blocks.append(
                np.column_stack([self.q[:, j], self.dq[:, j], self.q_d[:, j], self.e[:, j], self.s[:, j], self.tau[:, j]])
            )
        if self.theta_hat is not None:
            header += [f"{name}_hat" for name in self.parameter_names]
            blocks.append(self.theta_hat)
        header.append("V")
        blocks.append((self.V if self.V is not None else np.full(self.time.shape, np.nan))[:, None])
        return header, np.hstack(blocks)

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write the trajectory CSV atomically.

        Columns: ``time``; per joint ``q_<j>, dq_<j>, q_d_<j>, e_<j>, s_<j>, tau_<j>``; then
        ``<parameter>_hat`` per adapted parameter; then ``V`` (empty when not defined). Numbers
        are written with 17 significant digits, so equal runs give byte-identical files.
        """
        header, data = self.columns()
        atomic_write_text(path, _csv_text(header, data))


def _csv_text(header: list[str], data: np.ndarray) -> str:
    buffer = io.StringIO()
    buffer.write(",".join(header) + "\n")
    if data.size:
        np.savetxt(buffer, data, delimiter=",", fmt="%.17g")
    return buffer.getvalue().replace("nan", "")
