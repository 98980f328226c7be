r"""How accurate is the integration? A step-doubling estimate on the first part of a run.

The same closed loop (plant, controller, trajectory, noise) is integrated again over a window
:math:`[0, T_w]` with another step. RK4's error is :math:`C\,dt^4 + O(dt^5)`, so Richardson's
estimate of the error of the run's samples :math:`x_{dt}` is either

.. math:: \varepsilon(t_k) \approx \tfrac{1}{15}\,\bigl(x_{2dt}(t_k) - x_{dt}(t_k)\bigr)
          \quad\text{(doubled step)}\qquad\text{or}\qquad
          \varepsilon(t_k) \approx \tfrac{16}{15}\,\bigl(x_{dt}(t_k) - x_{dt/2}(t_k)\bigr)
          \quad\text{(halved step)}.

The doubled step costs a quarter of the halved one (half the steps instead of twice as many)
and is computed first; it needs :math:`2dt` to be in RK4's asymptotic range as well, and the
terms it neglects bias it (on the two-link arm, against the error measured with a 16x finer
step: 1.09x at ``dt = 1 ms``, 1.5x at 4 ms, where the halved step is within 1 %; at 8 ms the
doubled step diverges). So it is kept only when it is at most half the warning level; when it
is above that, or does not apply (the doubled-step run diverges, or a sampled controller's
period is not a multiple of 2 dt), the halved step decides, and only the halved step ever
warns. ``method`` in the entry says which one was used.

It is reported against the tracking error over the same window (the numbers a reader looks
at): an integration error above 10 % of the tracking error means the tracking numbers are partly
numerical. Estimates below 1e-9 rad (rad/s) never warn: an exact tracker's error is integration
error by construction.
"""

from __future__ import annotations

import math

import numpy as np

from adaptrack.errors import InvalidParameter, SimulationDiverged

__all__ = ["ACCURACY_FLOOR", "ACCURACY_FRACTION", "integration_accuracy"]

#: The estimate warns above this fraction of the tracking error.
ACCURACY_FRACTION = 0.1
#: ... and above this absolute level [rad, rad/s]: an exact tracker's error is integration error
#: by construction, which is not worth a warning.
ACCURACY_FLOOR = 1e-9


def integration_accuracy(make_simulation, result, *, window: float = 20.0, compare: float = 5.0,
                         method: str = "auto", progress=None, exclusive=None) -> dict:
    r"""Step-doubling estimate of the integration error of ``result`` over ``[0, window]``.

    Args:
        make_simulation: ``make_simulation(dt, duration)`` returns the same simulation with another
            step and duration (a new :class:`~adaptrack.sim.simulation.Simulation`).
        result: The run's :class:`~adaptrack.sim.results.Result` (step ``result.time[1]``).
        window: Length [s] of the re-integrated window from t = 0 (the whole run when shorter).
        compare: The errors are compared over the window's last ``compare`` seconds, where the
            headline numbers (``rmse_last5``) are read.
        method: ``"auto"`` (the doubled step, the halved one when that would warn or does not
            apply: module notes), ``"half"`` or ``"double"`` (that one only; ``"double"`` falls
            back to ``"half"`` where it does not apply).
        progress: ``progress(done, total)`` passed to the second run (e.g. to stop it by raising).
        exclusive: Passed to the second run's :meth:`~adaptrack.sim.simulation.Simulation.run`.

    Returns:
        ``{"window", "compared_over", "dt", "reference_dt", "method", "q_error", "dq_error",
        "q_error_max", "dq_error_max", "tracking_error", "velocity_error", "q_ratio", "dq_ratio",
        "warning"}``: the RMS of the estimated errors of q [rad] and q̇ [rad/s] and of the tracking
        errors e, ė over the compared span, their ratios, the largest estimated errors over the
        window, and the warning text (``None`` when both ratios are within 10 %); or
        ``{"absent": reason}``.
    """
    if method not in ("auto", "half", "double"):
        raise InvalidParameter(f"method: {method!r}; allowed values: 'auto', 'half', 'double'")
    if result.time.size < 3 or not result.completed:
        return {"absent": "the run did not complete (diverged)"}
    dt = float(result.time[1] - result.time[0])
    steps = max(1, min(result.time.size - 1, int(round(window / dt))))
    if method != "half" and steps >= 4:
        pairs = steps // 2
        try:
            doubled = make_simulation(2 * dt, pairs * 2 * dt).run(progress, exclusive=exclusive)
        except (SimulationDiverged, InvalidParameter):
            doubled = None
        if doubled is not None and doubled.time.size == pairs + 1:
            rows = slice(0, 2 * pairs + 1, 2)
            q_diff = (np.asarray(doubled.q) - result.q[rows]) / 15.0
            dq_diff = (np.asarray(doubled.dq) - result.dq[rows]) / 15.0
            estimate = _estimate(result, dt, 2 * pairs, rows, q_diff, dq_diff, 2 * dt,
                                 "step doubling, Richardson, doubled step (RK4: error ~ (x_2dt - x_dt)/15)", compare)
            if method == "double" or _worst(estimate) <= ACCURACY_FRACTION / 2:
                return estimate
    try:
        fine = make_simulation(dt / 2, steps * dt).run(progress, exclusive=exclusive)
    except SimulationDiverged:
        return {"absent": f"the half-step run diverged within {steps * dt:g} s"}
    rows = slice(0, steps + 1)
    q_diff = (result.q[rows] - np.asarray(fine.q)[::2][: steps + 1]) * 16.0 / 15.0
    dq_diff = (result.dq[rows] - np.asarray(fine.dq)[::2][: steps + 1]) * 16.0 / 15.0
    return _estimate(result, dt, steps, rows, q_diff, dq_diff, dt / 2,
                     "step doubling, Richardson, halved step (RK4: error ~ 16/15 (x_dt - x_dt/2))", compare)


def _worst(estimate: dict) -> float:
    """The larger of an estimate's two ratios, each counted only above :data:`ACCURACY_FLOOR`."""
    return max(estimate["q_ratio"] if estimate["q_error"] > ACCURACY_FLOOR else 0.0,
               estimate["dq_ratio"] if estimate["dq_error"] > ACCURACY_FLOOR else 0.0)


def _estimate(result, dt, steps, rows, q_diff, dq_diff, reference_dt, method, compare) -> dict:
    """The entry of :func:`integration_accuracy` from the estimated errors at the samples ``rows``.

    Args:
        result: The run's result.
        dt: The run's step [s].
        steps: Steps of the window.
        rows: The run's samples the errors are estimated at (a slice of the window's samples).
        q_diff, dq_diff: Estimated errors of q [rad] and q̇ [rad/s] at those samples, shape (len(rows), nv).
        reference_dt: The step of the second run [s].
        method: How the estimate was made (one line).
        compare: Span [s] at the window's end over which the errors are compared.
    """
    time = result.time[: steps + 1]
    end = float(time[-1])
    # Compared where the headline numbers are read: the last `compare` seconds of the window (RMS).
    last_all = time >= end - compare - 1e-9
    last = last_all[rows]
    rms = lambda v, m: float(np.sqrt(np.mean(v[m] ** 2)))  # noqa: E731
    q_error, dq_error = rms(q_diff, last), rms(dq_diff, last)
    tracking = rms(np.asarray(result.e[: steps + 1]), last_all)
    velocity = rms(result.dq[: steps + 1] - np.asarray(result.dq_d[: steps + 1]), last_all)
    q_ratio = q_error / tracking if tracking > 0 else math.inf
    dq_ratio = dq_error / velocity if velocity > 0 else math.inf
    worst = max(q_ratio if q_error > ACCURACY_FLOOR else 0.0, dq_ratio if dq_error > ACCURACY_FLOOR else 0.0)
    span = f"{max(0.0, end - compare):g}-{end:g} s"
    warning = None
    if worst > ACCURACY_FRACTION:
        which = (f"q {q_error:.3g} rad against a tracking error of {tracking:.3g} rad" if worst == q_ratio
                 else f"dq {dq_error:.3g} rad/s against a velocity error of {velocity:.3g} rad/s")
        warning = (f"integration error estimate over {span} ({which}, RMS, {worst:.0%}) exceeds "
                   f"{ACCURACY_FRACTION:.0%}: the tracking numbers are partly numerical; use a smaller simulation.dt "
                   f"(e.g. {dt / 4:g} s)")
    return {
        "window": [0.0, steps * dt], "compared_over": [max(0.0, end - compare), end],
        "dt": dt, "reference_dt": reference_dt, "method": method,
        "q_error": q_error, "dq_error": dq_error, "q_error_max": float(np.max(np.abs(q_diff))),
        "dq_error_max": float(np.max(np.abs(dq_diff))), "tracking_error": tracking, "velocity_error": velocity,
        "q_ratio": q_ratio, "dq_ratio": dq_ratio, "warning": warning,
    }

