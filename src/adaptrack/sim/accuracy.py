r"""How accurate is the integration? A step-doubling estimate over the run.

The same closed loop (plant, controller, trajectory, noise) is integrated again over a window
:math:`[0, T_w]` (the whole run by default) with other steps. RK4's error is
:math:`C\,dt^4 + O(dt^5)`, so Richardson's estimate of the error of the run's samples
:math:`x_{dt}` is either

.. math:: \varepsilon(t_k) \approx \frac{x_{2dt}(t_k) - x_{dt}(t_k)}{\rho - 1}
          \quad\text{(doubled step)}\qquad\text{or}\qquad
          \varepsilon(t_k) \approx \tfrac{16}{15}\,\bigl(x_{dt}(t_k) - x_{dt/2}(t_k)\bigr)
          \quad\text{(halved step)}.

The doubled step costs a quarter of the halved one, but it needs :math:`2dt` in RK4's
asymptotic range, which :math:`dt` being there does not imply: with the fixed
:math:`\rho = 16` it was up to 2.8x low (the :math:`O(dt^5)` terms at :math:`2dt` cancelling
part of the :math:`dt^4` one) or 2.3x high. So it is checked with a third run at :math:`4dt`
(an eighth of the cost): the observed ratio
:math:`\rho = \|x_{4dt} - x_{2dt}\| / \|x_{2dt} - x_{dt}\|` (RMS over the compared span) is
:math:`2^4 = 16` in the asymptotic range; the doubled step is used, with that observed
:math:`\rho` (Richardson with the observed order), only when :math:`\rho` is within
:data:`ORDER_BAND` of 16 and the estimate is at most half the warning level. Otherwise (or when a
coarse run diverges, or a sampled controller's period is not a multiple of 4 dt) the halved step
decides (against the error measured with a 16x finer step: within 1-7 % on the two-link arms);
only the halved step ever warns. ``method`` in the entry says which one was used.

It is reported against the tracking error over the span where the headline metric is read
(the run's last :func:`~adaptrack.sim.results.headline_window` seconds): an integration error
above 10 % of the tracking error means the tracking numbers are partly numerical. Estimates
below the floor (1e-8 of the desired motion's amplitude, at least 1e-9 rad or rad/s) never
warn: an exact tracker's error is integration error by construction.
"""

from __future__ import annotations

import math

import numpy as np

from adaptrack.errors import InvalidParameter, SimulationDiverged

__all__ = [
    "ACCURACY_FLOOR",
    "ACCURACY_FRACTION",
    "INACCURATE_FRACTION",
    "ORDER_BAND",
    "controller_status",
    "integration_accuracy",
    "suggested_step",
]

#: The estimate warns above this fraction of the tracking error.
ACCURACY_FRACTION = 0.1
#: ... and above this absolute level [rad, rad/s] (at least; the runs of a scenario raise it to
#: 1e-8 of the desired motion's amplitude): an exact tracker's error is integration error by
#: construction, which is not worth a warning.
ACCURACY_FLOOR = 1e-9
#: The doubled step is trusted when the observed ratio rho is within this factor of 16 (RK4's 2^4).
ORDER_BAND = 1.5


def suggested_step(dt: float, ratio: float, target: float = ACCURACY_FRACTION / 2) -> float:
    """A step [s] at which an RK4 error of ``ratio`` (of the tracking error) at ``dt`` falls to ``target``.

    RK4's global error scales as dt^4: ``dt (target / ratio)^(1/4)``, rounded down to 1, 2 or 5 x 10^k.
    """
    from adaptrack.sim.step_check import suggest_step

    if not (ratio > target):
        return dt
    return suggest_step(dt * (target / ratio) ** 0.25, margin=1.0)


def integration_accuracy(
    make_simulation,
    result,
    *,
    window: float | None = None,
    compare: float | None = None,
    method: str = "auto",
    progress=None,
    exclusive=None,
    floor: tuple[float, float] = (ACCURACY_FLOOR, ACCURACY_FLOOR),
) -> dict:
    r"""Step-doubling estimate of the integration error of ``result`` over ``[0, window]``.

    Args:
        make_simulation: ``make_simulation(dt, duration)`` returns the same simulation with another
            step and duration (a new :class:`~adaptrack.sim.simulation.Simulation`).
        result: The run's :class:`~adaptrack.sim.results.Result` (step ``result.time[1]``).
        window: Length [s] of the re-integrated window from t = 0 (default and at most: the
            whole run).
        compare: The errors are compared over the window's last ``compare`` seconds (default
            the headline metric's :func:`~adaptrack.sim.results.headline_window` of the run: with
            the whole run re-integrated, exactly where ``rmse_last5`` is read).
        method: ``"auto"`` (the doubled step checked by a fourfold one, the halved one when that
            fails or would warn: module notes), ``"half"`` or ``"double"`` (that one only, with
            the fixed :math:`\rho = 16`; ``"double"`` falls back to ``"half"`` where it does not
            apply).
        progress: ``progress(done, total)`` passed to the second run (e.g. to stop it by raising).
        exclusive: Passed to the second run's :meth:`~adaptrack.sim.simulation.Simulation.run`.
        floor: Estimates of q [rad] and q̇ [rad/s] below these never warn.

    Returns:
        ``{"window", "compared_over", "dt", "reference_dt", "method", "q_error", "dq_error",
        "q_error_max", "dq_error_max", "tracking_error", "velocity_error", "q_ratio", "dq_ratio",
        "observed_ratio", "floor", "warning"}``: the RMS of the estimated errors of q [rad] and q̇
        [rad/s] and of the tracking errors e, ė over the compared span, their ratios, the largest
        estimated errors over the window, the doubled step's observed :math:`\rho` (``None``
        when not computed), and the warning text (``None`` when both ratios are within 10 %);
        or ``{"absent": reason}``.
    """
    from adaptrack.sim.results import headline_window

    if method not in ("auto", "half", "double"):
        raise InvalidParameter(f"method: {method!r}; allowed values: 'auto', 'half', 'double'")
    if result.time.size < 3 or not result.completed:
        return {"absent": "the run did not complete (diverged)"}
    dt = float(result.time[1] - result.time[0])
    length = float(result.time[-1] - result.time[0])
    window = length if window is None else min(float(window), length)
    compare = headline_window(length) if compare is None else float(compare)
    floor = (float(floor[0]), float(floor[1]))
    steps = max(1, min(result.time.size - 1, int(round(window / dt))))
    observed = None
    if method != "half" and steps >= 8:
        pairs = steps // 2 if method == "double" else (steps // 4) * 2
        doubled = _coarse(make_simulation, 2 * dt, pairs, progress, exclusive)
        if doubled is not None:
            rows = slice(0, 2 * pairs + 1, 2)
            diff_q = np.asarray(doubled.q) - result.q[rows]
            diff_dq = np.asarray(doubled.dq) - result.dq[rows]
            rho: float | None = 16.0
            if method == "auto":
                quadrupled = _coarse(make_simulation, 4 * dt, pairs // 2, progress, exclusive)
                rho = (
                    None
                    if quadrupled is None
                    else _observed_ratio(result, rows, pairs, compare, doubled, quadrupled, diff_q, diff_dq)
                )
                observed = rho
            if rho is not None and 16.0 / ORDER_BAND <= rho <= 16.0 * ORDER_BAND:
                estimate = _estimate(
                    result,
                    dt,
                    2 * pairs,
                    rows,
                    diff_q / (rho - 1.0),
                    diff_dq / (rho - 1.0),
                    2 * dt,
                    f"step doubling, Richardson with the observed order, doubled step (RK4: error ~ "
                    f"(x_2dt - x_dt)/(rho - 1), rho = {rho:.3g} from a 4 dt run)"
                    if method == "auto"
                    else "step doubling, Richardson, doubled step (RK4: error ~ (x_2dt - x_dt)/15)",
                    compare,
                    floor,
                )
                estimate["observed_ratio"] = observed
                if method == "double" or _worst(estimate) <= ACCURACY_FRACTION / 2:
                    return estimate
    try:
        fine = make_simulation(dt / 2, steps * dt).run(progress, exclusive=exclusive)
    except SimulationDiverged:
        return {"absent": f"the half-step run diverged within {steps * dt:g} s"}
    rows = slice(0, steps + 1)
    q_diff = (result.q[rows] - np.asarray(fine.q)[::2][: steps + 1]) * 16.0 / 15.0
    dq_diff = (result.dq[rows] - np.asarray(fine.dq)[::2][: steps + 1]) * 16.0 / 15.0
    estimate = _estimate(
        result,
        dt,
        steps,
        rows,
        q_diff,
        dq_diff,
        dt / 2,
        "step doubling, Richardson, halved step (RK4: error ~ 16/15 (x_dt - x_dt/2))",
        compare,
        floor,
    )
    estimate["observed_ratio"] = observed
    return estimate


def _coarse(make_simulation, step: float, count: int, progress, exclusive):
    """The run with ``step`` over ``count`` steps, or ``None`` where it does not apply or diverges."""
    if count < 1:
        return None
    try:
        run = make_simulation(step, count * step).run(progress, exclusive=exclusive)
    except (SimulationDiverged, InvalidParameter):
        return None
    return run if run.time.size == count + 1 else None


def _observed_ratio(result, rows, pairs, compare, doubled, quadrupled, diff_q, diff_dq) -> float | None:
    r""":math:`\rho = \|x_{4dt} - x_{2dt}\| / \|x_{2dt} - x_{dt}\|` over the compared span.

    q and q̇ are taken together, each scaled by its own RMS.
    """
    time = result.time[rows]
    last = time >= float(time[-1]) - compare - 1e-9
    last4 = last[::2]
    coarse_q = np.asarray(quadrupled.q) - np.asarray(doubled.q)[::2]
    coarse_dq = np.asarray(quadrupled.dq) - np.asarray(doubled.dq)[::2]
    rms = lambda v, m: float(np.sqrt(np.mean(v[m] ** 2)))  # noqa: E731
    fine_q, fine_dq = rms(diff_q, last), rms(diff_dq, last)
    if not (fine_q > 0 and fine_dq > 0) or not np.all(np.isfinite([fine_q, fine_dq])):
        return None
    ratio_q, ratio_dq = rms(coarse_q, last4) / fine_q, rms(coarse_dq, last4) / fine_dq
    if not np.all(np.isfinite([ratio_q, ratio_dq])):
        return None
    # The farther from 16 of the two decides (both must be in the asymptotic range).
    return max((ratio_q, ratio_dq), key=lambda r: abs(math.log(r / 16.0)) if r > 0 else math.inf)


def _worst(estimate: dict) -> float:
    """The larger of an estimate's two ratios, each counted only above its floor."""
    floor_q, floor_dq = estimate["floor"]
    return max(
        estimate["q_ratio"] if estimate["q_error"] > floor_q else 0.0,
        estimate["dq_ratio"] if estimate["dq_error"] > floor_dq else 0.0,
    )


def _estimate(result, dt, steps, rows, q_diff, dq_diff, reference_dt, method, compare, floor) -> dict:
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
        floor: Estimates of q [rad] and q̇ [rad/s] below these never warn.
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
    worst = max(q_ratio if q_error > floor[0] else 0.0, dq_ratio if dq_error > floor[1] else 0.0)
    span = f"{max(0.0, end - compare):g}-{end:g} s"
    warning = None
    if worst > ACCURACY_FRACTION:
        which = (
            f"q {q_error:.3g} rad against a tracking error of {tracking:.3g} rad"
            if worst == q_ratio
            else f"dq {dq_error:.3g} rad/s against a velocity error of {velocity:.3g} rad/s"
        )
        warning = (
            f"integration error estimate over {span} ({which}, RMS, {worst:.0%}) exceeds "
            f"{ACCURACY_FRACTION:.0%}: the tracking numbers are partly numerical; use simulation.dt <= "
            f"{suggested_step(dt, worst):g} s (RK4's error ~ dt^4)"
        )
    return {
        "window": [0.0, steps * dt],
        "compared_over": [max(0.0, end - compare), end],
        "dt": dt,
        "reference_dt": reference_dt,
        "method": method,
        "q_error": q_error,
        "dq_error": dq_error,
        "q_error_max": float(np.max(np.abs(q_diff))),
        "dq_error_max": float(np.max(np.abs(dq_diff))),
        "tracking_error": tracking,
        "velocity_error": velocity,
        "q_ratio": q_ratio,
        "dq_ratio": dq_ratio,
        "floor": list(floor),
        "warning": warning,
    }


#: A run whose integration error estimate is at least this fraction of its tracking error is "inaccurate".
INACCURATE_FRACTION = 0.5


def controller_status(result, diverged: bool) -> tuple[str, str | None]:
    """``(status, reason)`` of one controller's run: ``"diverged"``, ``"inaccurate"`` or ``"ok"``.

    ``"inaccurate"``: the integration-accuracy estimate is at least :data:`INACCURATE_FRACTION`
    (half) of the tracking error the run reports, of q or of q̇ (above the estimate's floor): the
    tracking numbers are mostly numerical (an exact tracker's error is all numerical: about 100 %).
    """
    if diverged or not result.completed:
        return "diverged", "the run diverged: its error metrics are not defined"
    info = result.integration or {}
    if "absent" in info or not info:
        return "ok", None
    floor_q, floor_dq = info.get("floor", (0.0, 0.0))
    for key, label, unit, floor, tracking in (
        ("q_error", "q", "rad", floor_q, "tracking_error"),
        ("dq_error", "dq", "rad/s", floor_dq, "velocity_error"),
    ):
        value, reference = info.get(key), info.get(tracking)
        if value is not None and reference is not None and value > floor and value >= INACCURATE_FRACTION * reference:
            return "inaccurate", (
                f"integration error estimate of {label} {value:.3g} {unit} is "
                f"{value / reference if reference > 0 else math.inf:.0%} of the "
                f"{'tracking' if label == 'q' else 'velocity'} error {reference:.3g} {unit} it reports "
                f"(use a smaller simulation.dt)"
            )
    return "ok", None
