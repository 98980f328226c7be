r"""Desired joint trajectories with analytic first and second derivatives.

Every trajectory maps a time :math:`t` in [s] to :math:`(q_d, \dot q_d, \ddot q_d)`, each of
shape (nv,), through :meth:`Trajectory.evaluate`; :meth:`Trajectory.sample` does the same for
an array of times at once (shape (N, nv) each).
"""

from __future__ import annotations

import time as _time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from adaptrack.errors import InvalidParameter

__all__ = ["Fourier", "Quintic", "Setpoint", "SineSum", "Trajectory", "optimize_fourier", "sines"]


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
        values = [
            *self.offsets,
            *np.concatenate([np.ravel(r) for r in (*self.amplitudes, *self.omegas, *self.phases)] or [np.zeros(0)]),
        ]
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

    def evaluate(self, t):
        """One instant, for the step API: a few microseconds, equal bit for bit to :meth:`sample`.

        The same operations as :meth:`sample` in the same order (the sines of every term from one
        NumPy call, the sums per joint term by term).
        """
        plan = self.__dict__.get("_plan")
        if plan is None:
            terms = [
                (j, a, w, p)
                for j in range(self.nv)
                for a, w, p in zip(self.amplitudes[j], self.omegas[j], self.phases[j])
            ]
            plan = (
                np.array([w for _, _, w, _ in terms], float),
                np.array([p for *_, p in terms], float),
                [(j, a, a * w, a * w * w) for j, a, w, _ in terms],
            )
            object.__setattr__(self, "_plan", plan)
        omegas, phases, terms = plan
        arg = omegas * float(t) + phases
        sines, cosines = np.sin(arg).tolist(), np.cos(arg).tolist()
        q, dq, ddq = [float(v) for v in self.offsets], [0.0] * self.nv, [0.0] * self.nv
        for i, (j, a, aw, aww) in enumerate(terms):
            q[j] += a * sines[i]
            dq[j] += aw * cosines[i]
            ddq[j] -= aww * sines[i]
        return np.array(q), np.array(dq), np.array(ddq)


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


@dataclass(frozen=True)
class Fourier(Trajectory):
    r"""A finite Fourier series per joint (Swevers, Ganseman, Tükel, De Schutter & Van Brussel 1997).

    .. math:: q_{d,j}(t) = q_{0,j} + \sum_{l=1}^{L} \frac{a_{jl}}{\omega_f l}\sin(\omega_f l t)
              - \frac{b_{jl}}{\omega_f l}\cos(\omega_f l t),\qquad \omega_f = 2\pi f_f

    so :math:`\dot q_{d,j} = \sum_l a_{jl}\cos(\omega_f l t) + b_{jl}\sin(\omega_f l t)`: the
    motion is periodic with period :math:`1/f_f`, and :math:`a, b` are velocity amplitudes.

    Attributes:
        base_frequency: :math:`f_f` [Hz] (> 0).
        offsets: :math:`q_{0,j}` [rad], shape (nv,).
        a, b: Coefficients [rad/s], shape (nv, L).
    """

    base_frequency: float
    offsets: tuple[float, ...]
    a: tuple[tuple[float, ...], ...]
    b: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        nv = len(self.offsets)
        a, b = np.asarray(self.a, float), np.asarray(self.b, float)
        if a.ndim != 2 or a.shape[0] != nv or a.shape != b.shape:
            raise InvalidParameter(
                f"fourier: a and b must both have shape ({nv}, harmonics), got {a.shape} and {b.shape}"
            )
        if a.shape[1] < 1:
            raise InvalidParameter("fourier: needs at least one harmonic")
        if not (np.isfinite(self.base_frequency) and self.base_frequency > 0):
            raise InvalidParameter(f"fourier: base_frequency must be > 0 Hz, got {self.base_frequency}")
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(np.isfinite(self.offsets))):
            raise InvalidParameter("fourier: offsets and coefficients must be finite")
        object.__setattr__(self, "nv", nv)

    @property
    def harmonics(self) -> int:
        """L, the number of harmonics."""
        return len(self.a[0])

    @property
    def period(self) -> float:
        """:math:`1/f_f` [s]."""
        return 1.0 / self.base_frequency

    def sample(self, times):
        t = np.asarray(times, dtype=float)
        a, b = np.asarray(self.a, float), np.asarray(self.b, float)
        wl = 2.0 * np.pi * self.base_frequency * np.arange(1, a.shape[1] + 1)  # (L,)
        arg = t[:, None] * wl[None, :]  # (N, L)
        sin, cos = np.sin(arg), np.cos(arg)
        # Sums over the harmonics written out, term by term: a matrix product (BLAS) rounds a
        # row differently depending on how many rows it is given, and the engines sample the
        # run a chunk at a time; this way every instant gets the same bits however it is sampled.
        n = t.shape[0]
        q_sin, q_cos, dq_cos, dq_sin, ddq_sin, ddq_cos = (np.zeros((n, a.shape[0])) for _ in range(6))
        for l in range(a.shape[1]):  # noqa: E741 - l: the harmonic, as in the series
            s_l, c_l = sin[:, l : l + 1], cos[:, l : l + 1]
            q_sin += (s_l / wl[l]) * a[:, l]
            q_cos += (c_l / wl[l]) * b[:, l]
            dq_cos += c_l * a[:, l]
            dq_sin += s_l * b[:, l]
            ddq_sin += (-s_l * wl[l]) * a[:, l]
            ddq_cos += (c_l * wl[l]) * b[:, l]
        q = np.asarray(self.offsets, float)[None, :] + q_sin - q_cos
        return q, dq_cos + dq_sin, ddq_sin + ddq_cos

    def extremes(self, points: int = 2000) -> dict[str, np.ndarray]:
        """Min/max of position and max |velocity| per joint over one period (dense sampling)."""
        q, dq, ddq = self.sample(np.linspace(0.0, self.period, points, endpoint=False))
        return {
            "q_min": q.min(axis=0),
            "q_max": q.max(axis=0),
            "dq_max": np.abs(dq).max(axis=0),
            "ddq_max": np.abs(ddq).max(axis=0),
        }

    def check_limits(self, lower, upper, velocity, joint_names: Sequence[str] | None = None) -> None:
        """Raise :class:`InvalidParameter` naming the first joint whose limits the motion leaves."""
        ext = self.extremes()
        names = list(joint_names) if joint_names is not None else [str(j) for j in range(self.nv)]
        for j in range(self.nv):
            if ext["q_min"][j] < lower[j] - 1e-9 or ext["q_max"][j] > upper[j] + 1e-9:
                raise InvalidParameter(
                    f"fourier: joint '{names[j]}' moves over [{ext['q_min'][j]:.4g}, {ext['q_max'][j]:.4g}] rad, "
                    f"outside its limits [{lower[j]:.4g}, {upper[j]:.4g}]"
                )
            if ext["dq_max"][j] > velocity[j] + 1e-9:
                raise InvalidParameter(
                    f"fourier: joint '{names[j]}' reaches {ext['dq_max'][j]:.4g} rad/s, above its velocity limit "
                    f"{velocity[j]:.4g}"
                )


def _limits(model, margin: float, default_velocity: float):
    from adaptrack.model.robots import finite_joint_limits

    lower, upper, vmax = finite_joint_limits(model, default_velocity)
    centre, half = 0.5 * (upper + lower), 0.5 * (upper - lower)
    return centre - margin * half, centre + margin * half, margin * vmax


def optimize_fourier(
    robot,
    *,
    harmonics: int = 5,
    base_frequency: float = 0.1,
    seed: int = 0,
    iterations: int = 300,
    time_budget: float = 20.0,
    margin: float = 0.9,
    max_velocity: float | None = None,
    samples: int = 64,
    space=None,
    friction: bool = True,
) -> tuple[Fourier, dict]:
    r"""A Fourier excitation trajectory minimising the condition number of the base regressor.

    The objective is :math:`\operatorname{cond}(W_b)` of the standard regressor of the base
    parameters (:func:`~adaptrack.model.identifiability.base_parameters`) stacked at ``samples`` points
    of one period. Feasibility is built in: each joint's oscillation is scaled down until it
    stays within ``margin`` of its position range and velocity limit (``max_velocity`` caps
    it further), so the optimiser (L-BFGS-B from ``seed``-drawn starts, at most
    ``iterations`` objective evaluations in all, stopped after ``time_budget`` seconds) works
    unconstrained. Deterministic for a given seed unless the time budget cuts it short.

    Returns:
        ``(trajectory, info)``; ``info`` has ``cond``, ``evaluations``, ``seconds``, ``stopped``
        (``"iterations"``, ``"time_budget"`` or ``"converged"``), ``base_rank``.
    """
    import scipy.optimize

    from adaptrack.model.identifiability import base_parameters
    from adaptrack.model.parameters import ParameterSpace
    from adaptrack.model.regressor import Dynamics

    if harmonics < 1 or iterations < 1 or samples < 4 or not (0 < margin <= 1) or base_frequency <= 0:
        raise InvalidParameter(
            "optimize_fourier: harmonics >= 1, iterations >= 1, samples >= 4, 0 < margin <= 1, "
            "base_frequency > 0 required"
        )
    model = robot.model
    nv = int(model.nv)
    space = ParameterSpace.for_robot(robot) if space is None else space
    base = base_parameters(robot, space, friction=friction, seed=seed)
    dyn = Dynamics.for_space(model, space)
    lo, hi, vlim = _limits(model, margin, 3.0)
    if max_velocity is not None:
        vlim = np.minimum(vlim, float(max_velocity))
    wf = 2.0 * np.pi * base_frequency
    wl = wf * np.arange(1, harmonics + 1)
    t = np.arange(samples) / samples / base_frequency
    arg = t[:, None] * wl[None, :]
    S, C = np.sin(arg), np.cos(arg)
    cols = base.independent
    L = harmonics

    def build(x):
        offsets = lo + (hi - lo) * (0.5 + 0.5 * np.tanh(x[:nv]))  # inside the (margin) range
        a = x[nv : nv + nv * L].reshape(nv, L)
        b = x[nv + nv * L :].reshape(nv, L)
        osc = (S / wl) @ a.T - (C / wl) @ b.T
        vel = C @ a.T + S @ b.T
        scale = np.ones(nv)
        up, down = osc.max(axis=0), osc.min(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = np.minimum(scale, np.where(up > 0, (hi - offsets) / up, np.inf))
            scale = np.minimum(scale, np.where(down < 0, (lo - offsets) / down, np.inf))
            scale = np.minimum(scale, np.where(np.abs(vel).max(axis=0) > 0, vlim / np.abs(vel).max(axis=0), np.inf))
        scale = np.clip(scale, 0.0, None) * 0.999  # dense-grid extremes can exceed the samples
        return offsets, a * scale[:, None], b * scale[:, None]

    def objective(x):
        offsets, a, b = build(x)
        traj = Fourier(base_frequency, tuple(offsets), tuple(map(tuple, a)), tuple(map(tuple, b)))
        q, dq, ddq = traj.sample(t)
        W = np.vstack([dyn.standard_regressor(q[k], dq[k], ddq[k])[:, cols] for k in range(samples)])
        sv = np.linalg.svd(W, compute_uv=False)
        return float(np.log(sv[0] / max(sv[-1], 1e-300)))

    rng = np.random.default_rng(seed)
    started = _time.perf_counter()
    state: dict[str, Any] = {"evals": 0, "best": np.inf, "x": None, "stopped": "converged"}

    def tracked(x):
        if state["evals"] >= iterations:
            state["stopped"] = "iterations"
            raise StopIteration
        if _time.perf_counter() - started > time_budget:
            state["stopped"] = "time_budget"
            raise StopIteration
        state["evals"] += 1
        value = objective(x)
        if value < state["best"]:
            state["best"], state["x"] = value, x.copy()
        return value

    dim = nv * (1 + 2 * L)
    while state["stopped"] == "converged" and state["evals"] < iterations:
        x0 = np.concatenate([rng.normal(scale=0.3, size=nv), rng.normal(scale=1.0, size=2 * nv * L)])
        try:
            scipy.optimize.minimize(
                tracked, x0, method="L-BFGS-B", options={"maxfun": iterations, "maxiter": iterations}
            )
        except StopIteration:
            break
        if state["evals"] >= iterations:
            state["stopped"] = "iterations"
        if state["evals"] + 2 * dim > iterations:  # not enough left for another start
            break
    offsets, a, b = build(state["x"])
    trajectory = Fourier(
        float(base_frequency), tuple(map(float, offsets)), tuple(map(tuple, a.tolist())), tuple(map(tuple, b.tolist()))
    )
    info = {
        "cond": float(np.exp(state["best"])),
        "evaluations": state["evals"],
        "seconds": _time.perf_counter() - started,
        "stopped": state["stopped"],
        "base_rank": base.rank,
    }
    return trajectory, info
