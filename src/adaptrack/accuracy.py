r"""How accurate is the integration? A step-doubling estimate on the first part of a run.

The same closed loop (plant, controller, trajectory, noise) is integrated again over a window
:math:`[0, T_w]` with half the step; RK4's error is :math:`O(dt^4)`, so Richardson's estimate of
the error of the run's samples is

.. math:: \varepsilon(t_k) \approx \tfrac{16}{15}\,\bigl(x_{dt}(t_k) - x_{dt/2}(t_k)\bigr).

It is reported against the tracking error over the same window (the numbers a reader looks
at): an integration error above 10 % of the tracking error means the tracking numbers are partly
numerical. Estimates below 1e-9 rad (rad/s) never warn: an exact tracker's error is integration
error by construction.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SimulationDiverged

__all__ = ["ACCURACY_FLOOR", "ACCURACY_FRACTION", "integration_accuracy"]

#: The estimate warns above this fraction of the tracking error.
ACCURACY_FRACTION = 0.1
#: ... and above this absolute level [rad, rad/s]: an exact tracker's error is integration error
#: by construction, which is not worth a warning.
ACCURACY_FLOOR = 1e-9


def integration_accuracy(make_simulation, result, *, window: float = 20.0, compare: float = 5.0) -> dict:
    r"""Step-doubling estimate of the integration error of ``result`` over ``[0, window]``.

    Args:
        make_simulation: ``make_simulation(dt, duration)`` returns the same simulation with another
            step and duration (a new :class:`~adaptrack.simulation.Simulation`).
        result: The run's :class:`~adaptrack.results.Result` (step ``result.time[1]``).
        window: Length [s] of the re-integrated window from t = 0 (the whole run when shorter).
        compare: The errors are compared over the window's last ``compare`` seconds, where the
            headline numbers (``rmse_last5``) are read.

    Returns:
        ``{"window", "compared_over", "dt", "reference_dt", "method", "q_error", "dq_error",
        "q_error_max", "dq_error_max", "tracking_error", "velocity_error", "q_ratio", "dq_ratio",
        "warning"}``: the RMS of the estimated errors of q [rad] and q̇ [rad/s] and of the tracking
        errors e, ė over the compared span, their ratios, the largest estimated errors over the
        window, and the warning text (``None`` when both ratios are within 10 %); or
        ``{"absent": reason}``.
    """
    if result.time.size < 3 or not result.completed:
        return {"absent": "the run did not complete (diverged)"}
    dt = float(result.time[1] - result.time[0])
    steps = max(1, min(result.time.size - 1, int(round(window / dt))))
    duration = steps * dt
    try:
        fine = make_simulation(dt / 2, duration).run()
    except SimulationDiverged:
        return {"absent": f"the half-step run diverged within {duration:g} s"}
    coarse_q, coarse_dq = result.q[: steps + 1], result.dq[: steps + 1]
    q_diff = (coarse_q - fine.q[::2][: steps + 1]) * 16.0 / 15.0
    dq_diff = (coarse_dq - fine.dq[::2][: steps + 1]) * 16.0 / 15.0
    # Compared where the headline numbers are read: the last `compare` seconds of the window (RMS).
    time = result.time[: steps + 1]
    last = time >= time[-1] - compare - 1e-9
    rms = lambda v: float(np.sqrt(np.mean(v[last] ** 2)))  # noqa: E731
    q_error, dq_error = rms(q_diff), rms(dq_diff)
    tracking = rms(result.e[: steps + 1])
    velocity = rms(coarse_dq - result.dq_d[: steps + 1])
    q_ratio = q_error / tracking if tracking > 0 else math.inf
    dq_ratio = dq_error / velocity if velocity > 0 else math.inf
    worst = max(q_ratio if q_error > ACCURACY_FLOOR else 0.0, dq_ratio if dq_error > ACCURACY_FLOOR else 0.0)
    span = f"{max(0.0, float(time[-1]) - compare):g}-{float(time[-1]):g} s"
    warning = None
    if worst > ACCURACY_FRACTION:
        which = (f"q {q_error:.3g} rad against a tracking error of {tracking:.3g} rad" if worst == q_ratio
                 else f"dq {dq_error:.3g} rad/s against a velocity error of {velocity:.3g} rad/s")
        warning = (f"integration error estimate over {span} ({which}, RMS, {worst:.0%}) exceeds "
                   f"{ACCURACY_FRACTION:.0%}: the tracking numbers are partly numerical; use a smaller simulation.dt "
                   f"(e.g. {dt / 4:g} s)")
    return {
        "window": [0.0, duration], "compared_over": [max(0.0, float(time[-1]) - compare), float(time[-1])],
        "dt": dt, "reference_dt": dt / 2, "method": "step doubling, Richardson (RK4: error ~ 16/15 (x_dt - x_dt/2))",
        "q_error": q_error, "dq_error": dq_error, "q_error_max": float(np.max(np.abs(q_diff))),
        "dq_error_max": float(np.max(np.abs(dq_diff))), "tracking_error": tracking, "velocity_error": velocity,
        "q_ratio": q_ratio, "dq_ratio": dq_ratio, "warning": warning,
    }
