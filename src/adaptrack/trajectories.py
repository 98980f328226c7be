r"""Desired joint trajectories with analytic first and second derivatives.

Every trajectory maps a time :math:`t` in [s] to :math:`(q_d, \dot q_d, \ddot q_d)`, each of
shape (nv,), through :meth:`Trajectory.evaluate`; :meth:`Trajectory.sample` does the same for
an array of times at once (shape (N, nv) each).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InvalidParameter

__all__ = ["Quintic", "Setpoint", "SineSum", "Trajectory", "sines"]


class Trajectory(ABC):
    """A twice-differentiable desired motion in joint space."""

    nv: int

    @abstractmethod
    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at ``times``, each shape (N, nv)."""

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at time ``t`` [s], each shape (nv,)."""
        q, dq, ddq = self.sample(np.array([float(t)]))
        return q[0], dq[0], ddq[0]


@dataclass(frozen=True)
class SineSum(Trajectory):
    r"""Per joint, :math:`q_{d,j}(t) = o_j + \sum_k a_{jk}\sin(\omega_{jk} t + \varphi_{jk})`.

    Attributes:
        offsets: :math:`o_j` in [rad] (or [m]), shape (nv,).
        amplitudes: Per joint, the amplitudes :math:`a_{jk}` [rad].
        omegas: Per joint, the angular frequencies :math:`\omega_{jk}` [rad/s].
        phases: Per joint, the phases :math:`\varphi_{jk}` [rad].
    """

    offsets: tuple[float, ...]
    amplitudes: tuple[tuple[float, ...], ...]
    omegas: tuple[tuple[float, ...], ...]
    phases: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        nv = len(self.offsets)
        for label, rows in (("amplitudes", self.amplitudes), ("omegas", self.omegas), ("phases", self.phases)):
            if len(rows) != nv:
                raise InvalidParameter(f"sines: {label} has {len(rows)} joints, offsets {nv}")
        for j in range(nv):
            if not len(self.amplitudes[j]) == len(self.omegas[j]) == len(self.phases[j]):
                raise InvalidParameter(f"sines: joint {j} has mismatched amplitude/omega/phase lists")
        values = [*self.offsets, *np.concatenate([np.ravel(r) for r in (*self.amplitudes, *self.omegas, *self.phases)] or [[]])]
        if not np.all(np.isfinite(values)):
            raise InvalidParameter("sines: every amplitude, frequency, phase and offset must be finite")
        object.__setattr__(self, "nv", nv)

    @classmethod
    def single(cls, amplitude: float, omega: float, phase: float = 0.0, offset: float = 0.0) -> SineSum:
        """One joint, one sine."""
        return cls((offset,), ((amplitude,),), ((omega,),), ((phase,),))

    def sample(self, times):
        t = np.asarray(times, dtype=float)[:, None]
        nv = self.nv
        q = np.tile(np.asarray(self.offsets, float), (t.shape[0], 1))
        dq = np.zeros_like(q)
        ddq = np.zeros_like(q)
        for j in range(nv):
            for a, w, p in zip(self.amplitudes[j], self.omegas[j], self.phases[j]):
                arg = w * t[:, 0] + p
                sin, cos = np.sin(arg), np.cos(arg)
                q[:, j] += a * sin
                dq[:, j] += a * w * cos
                ddq[:, j] -= a * w * w * sin
        return q, dq, ddq


@dataclass(frozen=True)
class Setpoint(Trajectory):
    """A constant desired position, zero velocity and acceleration.

    Attributes:
        position: Desired position per joint [rad], shape (nv,).
    """

    position: tuple[float, ...]

    def __post_init__(self) -> None:
        if not np.all(np.isfinite(self.position)):
            raise InvalidParameter("setpoint: position must be finite")
        object.__setattr__(self, "nv", len(self.position))

    def sample(self, times):
        n = np.asarray(times).shape[0]
        q = np.tile(np.asarray(self.position, float), (n, 1))
        return q, np.zeros_like(q), np.zeros_like(q)


@dataclass(frozen=True)
class Quintic(Trajectory):
    r"""Point-to-point quintic segments through waypoints, at rest at every waypoint.

    Between waypoints :math:`p_i` at :math:`t_i` and :math:`p_{i+1}` at :math:`t_{i+1}`,
    :math:`q_d = p_i + (p_{i+1}-p_i)\,(10u^3 - 15u^4 + 6u^5)` with
    :math:`u = (t-t_i)/(t_{i+1}-t_i)`: zero velocity and acceleration at both ends. Before the
    first time the motion holds the first waypoint, after the last it holds the last.

    Attributes:
        times: Waypoint times [s], strictly increasing, shape (K,).
        positions: Waypoints, shape (K, nv).
    """

    times: tuple[float, ...]
    positions: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.times, float)
        p = np.asarray(self.positions, float)
        if t.ndim != 1 or len(t) < 2:
            raise InvalidParameter("quintic: needs at least two waypoint times")
        if p.ndim != 2 or p.shape[0] != len(t):
            raise InvalidParameter(f"quintic: positions must have shape ({len(t)}, nv), got {p.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise InvalidParameter("quintic: times and positions must be finite")
        if np.any(np.diff(t) <= 0):
            raise InvalidParameter(f"quintic: waypoint times must be strictly increasing, got {list(t)}")
        object.__setattr__(self, "nv", p.shape[1])

    def sample(self, times):
        t_way = np.asarray(self.times, float)
        p_way = np.asarray(self.positions, float)
        t = np.clip(np.asarray(times, float), t_way[0], t_way[-1])
        seg = np.clip(np.searchsorted(t_way, t, side="right") - 1, 0, len(t_way) - 2)
        t0, t1 = t_way[seg], t_way[seg + 1]
        duration = (t1 - t0)[:, None]
        u = ((t - t0) / (t1 - t0))[:, None]
        delta = p_way[seg + 1] - p_way[seg]
        s = u**3 * (10 - 15 * u + 6 * u**2)
        ds = 30 * u**2 * (1 - u) ** 2 / duration
        dds = 60 * u * (1 - u) * (1 - 2 * u) / duration**2
        raw = np.asarray(times, float)
        outside = ((raw < t_way[0]) | (raw > t_way[-1]))[:, None]
        q = p_way[seg] + delta * s
        dq = np.where(outside, 0.0, delta * ds)
        ddq = np.where(outside, 0.0, delta * dds)
        return q, dq, ddq


def sines(offsets: Sequence[float], terms: Sequence[Sequence[tuple[float, float, float]]]) -> SineSum:
    """Build a :class:`SineSum` from per-joint lists of ``(amplitude, omega, phase)``."""
    return SineSum(
        tuple(float(o) for o in offsets),
        tuple(tuple(float(a) for a, _, _ in row) for row in terms),
        tuple(tuple(float(w) for _, w, _ in row) for row in terms),
        tuple(tuple(float(p) for _, _, p in row) for row in terms),
    )
