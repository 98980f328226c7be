"""From logs to an identified model: read, process, stack, fit, check (:func:`identify`)."""

from __future__ import annotations

import os
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from adaptrack.errors import AdaptrackError
from adaptrack.identify.consistent import (
    INSTALL_HINT,
    ConsistentFit,
    MissingSolver,
    consistent_fit,
    payload_fit,
)
from adaptrack.identify.estimators import LeastSquares, least_squares, triangular, unexcited
from adaptrack.identify.log import ColumnMap, LogError, read_log
from adaptrack.identify.problem import Base, Friction, Problem, structural_base
from adaptrack.identify.processing import Processed, Processing, process
from adaptrack.model.identifiability import random_states

if TYPE_CHECKING:
    from adaptrack.model.robots import Robot

__all__ = ["ESTIMATORS", "Identification", "LogFit", "identify_logs"]

#: ``--estimator`` values.
ESTIMATORS = ("ols", "wls", "consistent")
#: Random configurations at which M(q) of each estimate is checked.
PD_SAMPLES = 10_000


@dataclass
class LogFit:
    """Fitted against measured torque on one log.

    Attributes:
        processed: The processed log.
        role: ``"identification"`` or ``"validation"``.
        tau: Measured (filtered) torque, shape (N, nv).
        tau_ls: Least-squares prediction, shape (N, nv).
        tau_consistent: Physically consistent prediction, or ``None``.
    """

    processed: Processed
    role: str
    tau: np.ndarray
    tau_ls: np.ndarray
    tau_consistent: np.ndarray | None = None

    def stats(self, which: str) -> dict:
        """``relative_error`` ‖τ−τ̂‖/‖τ‖ and per-joint RMSE [N m] of ``"least_squares"`` or ``"consistent"``."""
        pred = self.tau_ls if which == "least_squares" else self.tau_consistent
        res = self.tau - pred
        names = self.processed.log.joint_names
        return {
            "relative_error": float(np.linalg.norm(res) / max(np.linalg.norm(self.tau), 1e-300)),
            "rmse": {n: float(np.sqrt(np.mean(res[:, j] ** 2))) for j, n in enumerate(names)},
        }


@dataclass
class Identification:
    """The result of :func:`adaptrack.identify.identify`.

    Attributes:
        robot: The robot.
        problem: The unknowns and their regressor.
        base: The base parameters of the problem's columns.
        processing: The processing options.
        estimator: ``"ols"``, ``"wls"`` or ``"consistent"``.
        ls: The least-squares fit on the base parameters (WLS when asked; OLS for ``consistent``).
        x_ls: A full vector with those base parameters, nearest the prior, shape (p,).
        consistent: The physically consistent fit, or ``None``.
        fits: Fitted vs measured torque per log (identification then validation).
        pd_counts: Configurations where M(q) is positive definite, per estimate, and the total.
        timings: Seconds per stage.
        options: Everything asked, for identification.json.
        relative_error: ‖τ−τ̂‖/‖τ‖ over the identification logs, per estimate.
    """

    robot: Robot
    problem: Problem
    base: Base
    processing: Processing
    estimator: str
    ls: LeastSquares
    x_ls: np.ndarray
    consistent: ConsistentFit | None
    fits: list[LogFit]
    pd_counts: dict
    timings: dict
    options: dict = field(default_factory=dict)
    relative_error: dict = field(default_factory=dict)

    @property
    def x(self) -> np.ndarray:
        """The estimate taken to the model: the consistent one when fitted, else least squares."""
        return self.consistent.x if self.consistent is not None else self.x_ls

    def theta(self, which: str = "best") -> np.ndarray:
        """Every body's ten parameters (joint frames) of an estimate, shape (10 n,)."""
        x = self.x if which == "best" else (self.x_ls if which == "least_squares" else self.consistent.x)  # type: ignore[union-attr]  # None: raises
        return self.problem.full_theta(x)

    def write(self, out: str | os.PathLike, *, plots: bool = True, folder=None) -> Path:
        """Write the output folder (transactional); returns its path (see :mod:`adaptrack.identify.export`)."""
        from adaptrack.identify.export import write_outputs

        return write_outputs(self, Path(out), plots=plots, folder=folder)


def require_cvxpy() -> None:
    """Raise :class:`~adaptrack.identify.consistent.MissingSolver` when cvxpy cannot be imported."""
    try:
        import cvxpy  # noqa: F401
    except ImportError:
        raise MissingSolver(f"the physically consistent fit needs cvxpy and Clarabel: {INSTALL_HINT}") from None


def _load_robot(robot):
    from adaptrack.model.robots import load_robot

    if hasattr(robot, "model"):
        return robot
    return load_robot(robot)


def _stack(problem: Problem, base: Base, processed: Processed) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    W, known = problem.regressor(processed.q, processed.dq, processed.ddq)
    return W, known, processed.tau.reshape(-1)


def identify_logs(
    logs: Sequence[str | os.PathLike],
    robot,
    *,
    validate: Sequence[str | os.PathLike] = (),
    columns: ColumnMap | str | None = None,
    processing: Processing | None = None,
    friction: Friction | str | None = None,
    coulomb_smoothing: float | None = None,
    payload_only: str | None = None,
    bodies: Sequence[str] | None = None,
    estimator: str = "ols",
    prior: str | None = None,
    prior_distance: str = "logdet",
    prior_weight: float = 1e-3,
    mass_bounds: float | None = None,
    lmi_margin: float = 1e-6,
    solver: str | None = None,
    pd_samples: int = PD_SAMPLES,
    seed: int = 0,
) -> Identification:
    """Identify a robot's dynamics from logs (see :func:`adaptrack.identify.identify`)."""
    started = _time.perf_counter()
    timings: dict[str, float] = {}
    if estimator not in ESTIMATORS:
        raise AdaptrackError(f"--estimator {estimator}: allowed values: {', '.join(ESTIMATORS)}")
    if not logs:
        raise LogError("no log given")
    if estimator == "consistent" and payload_only is None:
        require_cvxpy()
    robot = _load_robot(robot)
    columns = columns if isinstance(columns, ColumnMap) else ColumnMap.parse(columns)
    processing = processing or Processing()
    if not isinstance(friction, Friction):
        friction = Friction.parse(friction, coulomb_smoothing)
    problem = Problem(robot, friction, bodies=bodies, payload_frame=payload_only)
    t = _time.perf_counter()
    base = structural_base(problem, seed=seed)
    timings["base_parameters"] = _time.perf_counter() - t
    processed_logs = []
    t = _time.perf_counter()
    for role, paths in (("identification", logs), ("validation", validate)):
        for path in paths:
            log = read_log(Path(path), robot.joint_names, columns, robot_name=robot.name)
            processed_logs.append((role, process(log, processing)))
    timings["read_and_process"] = _time.perf_counter() - t
    blocks = []
    t = _time.perf_counter()
    for role, proc in processed_logs:
        problem.check_motion(proc.log.path, proc.q)
        W, known, tau = _stack(problem, base, proc)
        blocks.append((role, proc, W, known, tau))
    timings["regressor"] = _time.perf_counter() - t
    ident = [b for b in blocks if b[0] == "identification"]
    Wb = np.vstack([b[2][:, base.independent] for b in ident])
    y = np.concatenate([b[4] - b[3] for b in ident])
    rows, r = Wb.shape
    paths = ", ".join(str(b[1].log.path) for b in ident)
    if rows <= r:
        n = rows // problem.nv
        raise LogError(
            f"{paths}: too few samples: {n} samples x {problem.nv} joints = {rows} equations after "
            f"processing, for {r} base parameters; log longer (or decimate less)"
        )
    t = _time.perf_counter()
    factor = triangular(Wb, y)
    missing = unexcited(factor[0])
    if missing.size:
        names = [base.names[i] for i in missing]
        shown = ", ".join(names[:8]) + (f", ... ({len(names) - 8} more)" if len(names) > 8 else "")
        raise LogError(
            f"{paths}: not excited: {len(names)} of {r} base parameter directions are not excited "
            f"independently ({shown}); excite every joint over its range (e.g. a Fourier trajectory)"
        )
    rate = ident[0][1].rate
    block = covariance_block(processing, rate)
    ls = least_squares(Wb, y, problem.nv, weighted=estimator == "wls", factor=factor, block=block)
    K = base.K
    correction = np.linalg.lstsq(K, ls.phi - K @ problem.prior, rcond=None)[0]
    x_ls = problem.prior + correction
    timings["least_squares"] = _time.perf_counter() - t
    fit = None
    if estimator == "consistent":
        t = _time.perf_counter()
        if problem.payload_frame is not None:
            fit = payload_fit(problem, K, ls.R, ls.z, ls.residual_norm, ls.y_norm, x_ls, margin=lmi_margin)
        else:
            fit = consistent_fit(
                problem,
                K,
                ls.R,
                ls.z,
                ls.residual_norm,
                ls.y_norm,
                prior=prior,
                distance=prior_distance,
                weight=prior_weight,
                margin=lmi_margin,
                mass_bounds=mass_bounds,
                solver=solver,
            )
        timings["consistent"] = _time.perf_counter() - t
    fits = []
    for role, proc, W, known, _ in blocks:
        n = proc.q.shape[0]
        tau_ls = (W[:, base.independent] @ ls.phi + known).reshape(n, problem.nv)
        tau_c = None if fit is None else (W @ fit.x + known).reshape(n, problem.nv)
        fits.append(LogFit(proc, role, proc.tau, tau_ls, tau_c))
    ident_fits = [f for f in fits if f.role == "identification"]
    tau_sq = sum(float(np.sum(f.tau**2)) for f in ident_fits)
    relative = {
        "least_squares": float(np.sqrt(sum(float(np.sum((f.tau - f.tau_ls) ** 2)) for f in ident_fits) / tau_sq))
    }
    if fit is not None:
        relative["consistent"] = fit.relative_error = float(
            np.sqrt(sum(float(np.sum((f.tau - f.tau_consistent) ** 2)) for f in ident_fits) / tau_sq)
        )
    t = _time.perf_counter()
    pd_counts = {"samples": int(pd_samples)}
    if pd_samples:
        q = random_states(robot.model, int(pd_samples), np.random.default_rng(seed + 1))[0]
        pd_counts["least_squares"] = mass_matrix_pd_count(robot.model, problem.full_theta(x_ls), q)
        if fit is not None:
            pd_counts["consistent"] = mass_matrix_pd_count(robot.model, problem.full_theta(fit.x), q)
    timings["mass_matrix_check"] = _time.perf_counter() - t
    timings["total"] = _time.perf_counter() - started
    options = {
        "robot": robot.name,
        "estimator": estimator,
        "columns": columns.as_dict(),
        "friction": list(friction.terms),
        "coulomb_smoothing": friction.smoothing,
        "payload_only": payload_only,
        "bodies": list(problem.body_labels) if payload_only is None else None,
        "prior": prior or "none",
        "prior_distance": prior_distance,
        "prior_weight": prior_weight,
        "mass_bounds": mass_bounds,
        "lmi_margin": lmi_margin,
        "solver": solver or "CLARABEL (SCS fallback)",
        "seed": seed,
    }
    return Identification(
        robot, problem, base, processing, estimator, ls, x_ls, fit, fits, pd_counts, timings, options, relative
    )


def covariance_block(processing: Processing, rate: float) -> int:
    """Samples per block of the covariance: twice the filter's correlation length :math:`f_s/f_c`, at least 10."""
    if not processing.cutoff:
        return 10
    return max(10, int(np.ceil(2.0 * rate / processing.cutoff)))


def mass_matrix_pd_count(model: pin.Model, theta: np.ndarray, q: np.ndarray) -> int:
    """Configurations (rows of ``q``) at which M(q) of the model with parameters ``theta`` is positive definite.

    Args:
        model: Kinematics (and armature) of the arm.
        theta: Every body's ten parameters (joint frames), shape (10 n,); need not be physical.
        q: Configurations, shape (count, nv).
    """
    m = model.copy()
    for j in range(1, m.njoints):
        values = np.asarray(theta[10 * (j - 1) : 10 * j], float)
        mass = values[0]
        if mass == 0.0:
            values = values.copy()
            values[0] = 1e-300  # FromDynamicParameters divides by the mass
        m.inertias[j] = pin.Inertia.FromDynamicParameters(values)
    data = m.createData()
    nv = m.nv
    lower = np.tril_indices(nv, -1)
    M = np.empty((q.shape[0], nv, nv))
    for k in range(q.shape[0]):
        upper = pin.crba(m, data, q[k])
        M[k] = upper
        M[k][lower] = M[k].T[lower]
    eig = np.linalg.eigvalsh(M)[:, 0]
    return int(np.sum(eig > 0.0))
