r"""System identification: from logs of (t, q, q̇, τ) to a model the controllers use.

``adaptrack identify LOG --robot NAME|URDF`` and :func:`identify` read logs (CSV or Parquet,
adaptrack's ``trajectory.csv`` names or a column map: :mod:`~adaptrack.identify.log`),
filter and differentiate them (:mod:`~adaptrack.identify.processing`), stack the regressor
with friction columns (:mod:`~adaptrack.identify.problem`), fit the base parameters by
ordinary or weighted least squares (:mod:`~adaptrack.identify.estimators`) and, optionally, a
physically consistent model (:mod:`~adaptrack.identify.consistent`), and write
``identification.json``, a URDF with the identified inertials, a scenario payload block and a
vendor load block (:mod:`~adaptrack.identify.export`) with the fitted torques per joint
(:mod:`~adaptrack.identify.report`). docs/identification.md describes the method.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

#: Public name -> the submodule that defines it (imported on first use, PEP 562: the command
#: line's parser and a scenario's model loader do not pay for NumPy, Pinocchio and SciPy).
_EXPORTS = {
    "ColumnMap": "log",
    "ESTIMATORS": "pipeline",
    "Friction": "problem",
    "Identification": "pipeline",
    "LogError": "log",
    "MissingSolver": "consistent",
    "Problem": "problem",
    "Processing": "processing",
    "read_log": "log",
}

if TYPE_CHECKING:
    from adaptrack.identify.consistent import MissingSolver
    from adaptrack.identify.log import ColumnMap, LogError, read_log
    from adaptrack.identify.pipeline import ESTIMATORS, Identification
    from adaptrack.identify.problem import Friction, Problem
    from adaptrack.identify.processing import Processing

__all__ = [
    "ColumnMap",
    "ESTIMATORS",
    "Friction",
    "Identification",
    "LogError",
    "MissingSolver",
    "Problem",
    "Processing",
    "identify",
    "read_log",
]


def identify(
    logs: str | os.PathLike | Sequence[str | os.PathLike],
    robot,
    *,
    validate: Sequence[str | os.PathLike] = (),
    out: str | os.PathLike | None = None,
    plots: bool = True,
    **options,
) -> Identification:
    """Identify a robot's dynamics from one or more logs.

    Args:
        logs: Log file(s) to identify from (CSV or Parquet).
        robot: A robot name (``"panda"``), a URDF path, or a :class:`~adaptrack.model.robots.Robot`.
        validate: Logs to validate on (residuals only).
        out: Write the output folder here (``None``: nothing is written).
        plots: Write the PNG figures and report.html (with ``out``).
        **options: ``columns`` (a :class:`ColumnMap` or its text), ``processing`` (a
            :class:`Processing`), ``friction`` (``"viscous,coulomb,offset"`` or a
            :class:`Friction`), ``coulomb_smoothing`` [rad/s], ``payload_only`` (a frame),
            ``bodies`` (link names), ``estimator`` (``"ols"``, ``"wls"``, ``"consistent"``),
            ``prior`` (``"urdf"``), ``prior_distance`` (``"logdet"``, ``"euclidean"``),
            ``prior_weight``, ``mass_bounds`` (relative), ``lmi_margin``, ``solver``,
            ``pd_samples``, ``seed``.

    Returns:
        The :class:`Identification`.

    Raises:
        LogError: A bad log (one line naming file and column).
        MissingSolver: ``estimator="consistent"`` without cvxpy (not for ``payload_only``).
    """
    from adaptrack.identify.pipeline import identify_logs

    paths = [logs] if isinstance(logs, (str, os.PathLike)) else list(logs)
    result = identify_logs(paths, robot, validate=validate, **options)
    if out is not None:
        result.write(out, plots=plots)
    return result


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'adaptrack.identify' has no attribute '{name}'")
    value = getattr(importlib.import_module(f"adaptrack.identify.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
