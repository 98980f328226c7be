"""A run's output files: CSVs, ``summary.json`` (and its phase table), the lesson's CSV, plots."""

from __future__ import annotations

import importlib.metadata
import json
import math
import platform
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from adaptrack.io.atomic import atomic_write_bytes, atomic_write_text
from adaptrack.io.tables import TABLE_FORMATS, csv_bytes, decimation, encode_table, write_table_file
from adaptrack.model.parameters import Parameterization
from adaptrack.outputs.run_folder import RunFolder
from adaptrack.sim.accuracy import INACCURATE_FRACTION, controller_status
from adaptrack.sim.diagnostics import clipping_record
from adaptrack.sim.results import HEADLINE_WINDOW, RMSE_DEFINITION, Result

if TYPE_CHECKING:
    from adaptrack.control.trajectories import Fourier
    from adaptrack.outputs.workers import PlotWorkers
    from adaptrack.scenario.runner import PreparedRun, RunOutcome

__all__ = [
    "csv_name",
    "estimate_output_bytes",
    "lesson_csv",
    "lesson_table",
    "open_run_folder",
    "phase_table",
    "recovery_threshold",
    "summary",
    "write_outputs",
]


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for dist in ("adaptrack", "pin", "numpy", "example-robot-data", "meshcat", "pydantic", "ruamel.yaml"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    return versions


def csv_name(outcome: RunOutcome, controller: str) -> str:
    """``trajectory.csv`` for the controller under test, ``trajectory_<name>.csv`` for baselines.

    The suffix follows ``outputs.format`` (``.parquet`` for Parquet).
    """
    suffix = TABLE_FORMATS[outcome.prepared.file.scenario.outputs.format]
    stem = "trajectory" if controller == outcome.prepared.controllers[0].name else f"trajectory_{controller}"
    return stem + suffix


def _table_file(path: Path, header: list[str], data: np.ndarray, outputs, metadata: dict) -> Path:
    """One table, decimated by ``outputs.every``, as ``outputs.format``, streamed into the staging folder."""
    rows = decimation(len(data), outputs.every)
    write_table_file(
        path,
        header,
        data,
        outputs.format,
        {**metadata, "every": outputs.every, "rows": len(rows)},
        rows=None if outputs.every == 1 else rows,
    )
    return path


def phase_table(outcome: RunOutcome, result: Result) -> list[dict]:
    """Per payload phase reached by the run: RMSE, RMSE over its last 2 s, torque RMS (effort).

    A run that stopped early (diverged) has rows only for the phases it reached; the last row
    ends at its last finite sample.
    """
    if not result.time.size:
        return []
    end = float(result.time[-1])
    reached = [t for t in result.event_times if t <= end]
    times = [0.0, *reached, end + 1e-9]
    rows = []
    for t0, t1 in zip(times[:-1], times[1:]):
        settled = max(t0, t1 - 2.0)
        rows.append(
            {
                "t_start": t0,
                "t_end": min(t1, end),
                "rmse": result.rmse_between(t0, t1),
                "rmse_last2": result.rmse_between(settled, t1),
                "torque_rms": result.torque_rms_between(t0, t1),
            }
        )
    return rows


def recovery_threshold(prep: PreparedRun) -> dict:
    """The recovery threshold on |e| common to every controller of the run, with how it was set.

    ``outputs.recovery_tolerance`` [rad] when given, else ``outputs.recovery_fraction`` times the
    desired motion's amplitude (:func:`~adaptrack.sim.results.motion_amplitude`, sampled at 10 001
    instants over the run).

    Returns:
        ``{"threshold": rad, "amplitude": rad, "fraction": f or None, "tolerance": rad or None,
        "rule": text}``.
    """
    from adaptrack.sim.results import motion_amplitude

    outputs = prep.file.scenario.outputs
    duration = prep.file.scenario.simulation.duration
    amplitude = motion_amplitude(prep.trajectory.sample(np.linspace(0.0, duration, 10_001))[0])
    if outputs.recovery_tolerance is not None:
        tolerance = float(outputs.recovery_tolerance)
        return {
            "threshold": tolerance,
            "amplitude": amplitude,
            "fraction": None,
            "tolerance": tolerance,
            "rule": f"|e| within {tolerance:g} rad (outputs.recovery_tolerance), every controller alike",
        }
    fraction = float(outputs.recovery_fraction)
    threshold = max(fraction * amplitude, 1e-9)
    return {
        "threshold": threshold,
        "amplitude": amplitude,
        "fraction": fraction,
        "tolerance": None,
        "rule": (
            f"|e| within {fraction:.3g} x the desired motion's amplitude {amplitude:.4g} rad "
            f"= {threshold:.3g} rad (outputs.recovery_fraction), every controller alike, to the end of the phase"
        ),
    }


def summary(outcome: RunOutcome) -> dict:
    """The ``summary.json`` content.

    After the run's integration-accuracy estimates: :meth:`~adaptrack.scenario.runner.RunOutcome.settle`.
    """
    outcome.settle()
    prep = outcome.prepared
    sc = prep.file.scenario
    robot = prep.robot
    main = outcome.main
    controllers = {}
    recovery = recovery_threshold(prep)
    for name, result in outcome.results.items():
        metrics = _clean(result.metrics().as_dict(result.joint_names))
        status, reason = controller_status(result, name in outcome.diverged)
        if status == "diverged":  # no error metric of a diverged run: they are kept apart, marked partial
            metrics = {"partial_until_divergence": metrics}
        entry = {
            "status": status,
            **({"status_reason": reason} if reason else {}),
            **metrics,
            "completed": result.completed,
            "file": csv_name(outcome, name),
            **({"csv": csv_name(outcome, name)} if sc.outputs.format == "csv" else {}),
            "phases": _clean(phase_table(outcome, result)),
            "effort": _clean(result.effort()),
            "clipping": clipping_record(prep.simulations[list(outcome.results).index(name)], result),
            "recovery": _clean(result.recovery_times(recovery["threshold"])),
            **({"integration": _clean(result.integration)} if result.integration is not None else {}),
            "lyapunov": {"computed": True} if result.V is not None else {"computed": False, "reason": result.V_note},
            **_controller_record(prep, name),
        }
        if name in outcome.diverged:
            exc = outcome.diverged[name]
            entry["diverged"] = {
                "time": exc.time,
                "quantity": exc.quantity,
                "name": exc.index_name,
                "message": str(exc),
            }
        controllers[name] = entry
    parameters: dict[str, dict[str, Any]] = {}
    # The truth once per payload phase reached (in time order; phase_starts gives their times).
    first_of_phase: np.ndarray | list[int] = np.unique(main.phase, return_index=True)[1] if main.phase.size else []
    if main.theta_hat is not None and main.theta_hat.shape[0]:
        assert main.theta_true is not None  # logged with the estimates
        for i, name in enumerate(main.parameter_names):
            parameters[name] = {
                "true": float(main.theta_true[-1, i]),
                "true_by_phase": [float(main.theta_true[k, i]) for k in first_of_phase],
                "initial": float(main.theta_hat[0, i]),
                "final": float(main.theta_hat[-1, i]),
            }
    payloads = []
    for item in prep.payloads:
        p = item.payload
        payloads.append(
            {
                "name": p.name,
                "frame": p.frame,
                "mass": p.mass,
                "com": list(p.com),
                "inertia": [list(r) for r in p.inertia],
                "shape": None if p.shape is None else {p.shape[0]: list(p.shape[1])},
                "t_on": item.t_on,
                "t_off": None if math.isinf(item.t_off) else item.t_off,
            }
        )
    return {
        "scenario": str(prep.file.path),
        "name": prep.file.name,
        "scenario_sha256": prep.file.sha256,
        "seed": sc.seed,
        "complete": outcome.complete,
        "outputs": {
            "format": sc.outputs.format,
            "every": sc.outputs.every,
            "rows_written": int(len(decimation(len(main.time), sc.outputs.every))),
        },
        "versions": _versions(),
        "robot": {
            "name": robot.name,
            "source": robot.source,
            "urdf": str(robot.urdf_path),
            "locked_joints": list(robot.locked_joints),
            "dof": robot.nv,
            "joints": list(robot.joint_names),
        },
        "payloads": payloads,
        "simulation": sc.simulation.summary(),
        "plant": sc.plant.model_dump(mode="json"),
        "engine": _engine_summary(prep),
        "controller_under_test": prep.controllers[0].name,
        "metrics": {
            "rmse": RMSE_DEFINITION,
            "last_window": main.metrics().window,
            "last_window_rule": (
                f"the run's last {HEADLINE_WINDOW:g} s (rmse_last{HEADLINE_WINDOW:g}), or its last half "
                f"when it is shorter than {2 * HEADLINE_WINDOW:g} s (labelled rmse_last<seconds>)"
            ),
            "recovery": recovery,
            "status": (
                f"ok; inaccurate: the integration error estimate is at least {INACCURATE_FRACTION:.0%} of the "
                "tracking (or velocity) error reported; diverged: no error metric (partial_until_divergence)"
            ),
        },
        "controllers": controllers,
        "parameters": parameters,
        **({"parameter_phase_starts": [float(main.time[k]) for k in first_of_phase]} if parameters else {}),
        **_identification_summary(prep, main),
        # Everything that differs between two runs of the same scenario and seed, in one block:
        # outside it, summary.json is byte-identical (like the CSVs).
        "volatile": {
            "wall_time": outcome.wall_time,
            "wall_time_by_controller": {name: result.wall_time for name, result in outcome.results.items()},
            **_step_times(prep, outcome),
            "command": " ".join(sys.argv),
        },
    }


def _step_times(prep: PreparedRun, outcome: RunOutcome) -> dict:
    """``step_time_by_controller``: the measured time per controller step (MuJoCo plant), if any."""
    times = {}
    for i, name in enumerate(outcome.results):
        timing = getattr(prep.simulations[i], "step_timing", None)
        if timing is not None:
            times[name] = timing
    return {"step_time_by_controller": times} if times else {}


def _engine_summary(prep: PreparedRun) -> dict:
    """Who simulated the arm, with the settings in force (defaults resolved)."""
    sim = prep.simulations[0]
    model = getattr(sim, "plant_model", None)
    if model is None:
        return {
            "plant": "pinocchio",
            "integrator": "rk4",
            "step": sim.dt,
            "control": sim.mode if sim.mode == "sampled" else "continuous",
        }
    return model.summary(sim)


def _controller_record(prep: PreparedRun, name: str) -> dict:
    """``type``, ``model`` and ``gains`` of one controller for summary.json (what the comparison compares)."""
    from adaptrack.control.registry import controller_type_of

    controller = next((c for c in prep.controllers if c.name == name), None)
    if controller is None:
        return {}
    choice = getattr(controller, "model_choice", None)
    gains = {"Lambda": controller.gains.Lambda.tolist(), "K_D": controller.gains.K_D.tolist()}
    pd = getattr(controller, "pd_gains", None)
    if pd is not None:
        gains = pd.as_dict()
    return {
        "type": controller_type_of(controller),
        "model": choice.as_dict() if choice is not None else "nominal",
        "gains": gains,
        **({"law": law.name} if (law := getattr(controller, "law", None)) is not None else {}),
    }


def _identification_summary(prep: PreparedRun, main: Result) -> dict:
    """``trajectory_optimization``, ``base_parameters`` (kind base) and ``diagnostics`` entries."""
    out: dict = {}
    info = getattr(prep.trajectory, "optimization", None)
    if info is not None:
        traj = cast("Fourier", prep.trajectory)  # the optimised trajectory
        out["trajectory_optimization"] = {
            **info,
            "base_frequency": traj.base_frequency,
            "offsets": list(traj.offsets),
            "a": [list(r) for r in traj.a],
            "b": [list(r) for r in traj.b],
        }
    controller = prep.controllers[0]
    param = getattr(controller, "parameterization", None)
    if param is not None and param.kind == "base":
        names = param.space.names
        out["base_parameters"] = {
            "rank": param.size,
            "base": [
                {"name": n, "terms": {names[i]: float(param.reading[k, i]) for i in np.flatnonzero(param.reading[k])}}
                for k, n in enumerate(param.names)
            ],
            "unidentifiable": _unidentifiable(param),
        }
    if main.diagnostics is not None:
        out["diagnostics"] = _clean(main.diagnostics.summary())
        fmt = prep.file.scenario.outputs.format
        out["diagnostics"]["file"] = f"diagnostics{TABLE_FORMATS[fmt]}"
        if fmt == "csv":
            out["diagnostics"]["csv"] = "diagnostics.csv"
    return out


def _unidentifiable(param: Parameterization) -> list[str]:
    """Analysed parameters that no base parameter reads (zero column of K)."""
    space = param.space
    read = np.any(param.reading != 0.0, axis=0)
    analysed = np.ones(space.size, dtype=bool)
    if not read[space.n_inertial :].any():  # friction blocks were held, not analysed
        analysed[space.n_inertial :] = False
    return [space.names[i] for i in np.flatnonzero(analysed & ~read)]


def _clean(value):
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def lesson_table(result: Result):
    """The lesson's own layout ``time,q,q_d,error,s,torque,J_hat,b_hat,h_hat`` as ``(header, rows)``.

    ``rows`` is a :class:`~adaptrack.sim.signals.Table`: computed a block of rows at a time as
    it is written.
    """
    from adaptrack.sim.signals import Table

    names = [n.split(".")[-1] for n in result.parameter_names]
    header = ["time", "q", "q_d", "error", "s", "torque", *[f"{n}_hat" for n in names]]
    columns = [lambda r: result.time[r][:, None]]
    columns += [
        lambda r, signal=signal: np.asarray(getattr(result, signal)[r])[:, :1]
        for signal in ("q", "q_d", "e", "s", "tau")
    ]
    theta_hat = result.theta_hat
    assert theta_hat is not None  # the lesson's controller adapts
    columns.append(lambda r: theta_hat[r])
    return header, Table(columns, len(result.time), len(header))


def lesson_csv(result: Result, every: int = 1) -> str:
    """The lesson's own layout (:func:`lesson_table`) as CSV text, one row in ``every``."""
    header, rows = lesson_table(result)
    return csv_bytes(header, rows[decimation(len(rows), every)]).decode("utf-8")


#: Characters per CSV value (17 significant digits, sign, point, exponent, comma), for the estimate.
_CSV_CHARS_PER_VALUE = 25
#: Allowance per PNG plot [bytes] (the bundled scenarios' plots are 40-150 KB).
_PNG_BYTES = 400_000
#: Fixed part of the allowance for report.html [bytes] (Plotly and meshcat inlined).
_REPORT_BYTES = 4_000_000
#: Per sample, logged value and controller [bytes] of report.html's compressed data.
_REPORT_BYTES_PER_VALUE = 4


def estimate_output_bytes(prep: PreparedRun, *, plots: bool = True, report: bool | None = None) -> int:
    """Upper estimate of the size [bytes] of a run's output files, checked against the free space.

    Per controller: one CSV row per sample, with ``time``, six columns per joint, one per
    adapted parameter, the commanded torques and ``V``; plus the lesson CSV, the diagnostics
    (at most one row per 10 ms), a PNG allowance per plot, an allowance for report.html, and
    1 MB for summary.json.
    """
    sc = prep.file.scenario
    n = sc.simulation.n_samples
    nv = prep.robot.nv
    total = 1 << 20
    for controller in prep.controllers:
        columns = 2 + 7 * nv + len(controller.parameter_names)
        total += n * columns * _CSV_CHARS_PER_VALUE
    if sc.outputs.lesson_csv:
        total += n * (6 + len(prep.controllers[0].parameter_names)) * _CSV_CHARS_PER_VALUE
    if sc.outputs.diagnostics:
        total += (n // 10 + 1) * (5 + 16) * _CSV_CHARS_PER_VALUE
    if plots:
        total += len(sc.outputs.plots) * _PNG_BYTES
    if (plots if report is None else report) and sc.outputs.report:
        total += _REPORT_BYTES + n * (1 + 7 * nv) * len(prep.controllers) * _REPORT_BYTES_PER_VALUE
    return total


def open_run_folder(prep: PreparedRun, *, plots: bool = True, report: bool | None = None) -> RunFolder:
    """The run's :class:`~adaptrack.outputs.run_folder.RunFolder`, opened (and so checked) now.

    Raises:
        OutputError: The folder cannot take the run (see :class:`~adaptrack.outputs.run_folder.RunFolder`).
    """
    estimate = estimate_output_bytes(prep, plots=plots, report=report)
    return RunFolder(prep.out_dir, estimate, what=prep.out_source)


def write_outputs(
    outcome: RunOutcome,
    *,
    plots: bool = True,
    report: bool | None = None,
    folder: RunFolder | None = None,
    workers: PlotWorkers | None = None,
) -> list[Path]:
    """Write CSVs, plots, ``report.html`` and summary.json as one transaction (:mod:`adaptrack.outputs.run_folder`).

    The files go to a staging folder; summary.json comes last, with a ``manifest`` (size and
    sha256 of every other file); then the staging folder replaces the run's folder as a whole.
    On any failure the run's folder is left exactly as it was.

    Args:
        outcome: The finished run.
        plots: Write the PNG plots of ``outputs.plots``.
        report: Write ``report.html`` when ``outputs.report`` is on (default: as ``plots``).
        folder: A folder opened before the run (:func:`open_run_folder`); default: open it now.
        workers: :class:`~adaptrack.outputs.workers.PlotWorkers` that draw the figures while the
            tables are written; default: the figures are drawn here, one after another.

    Returns:
        The paths of the written files, in the run's folder.

    Raises:
        OutputError: The outputs could not be written (nothing changed).
    """
    prep = outcome.prepared
    meta = {"scenario": prep.file.name, "units": "SI: s, rad, rad/s, N m (the column names say which)"}
    folder = open_run_folder(prep, plots=plots, report=report) if folder is None else folder
    try:
        _write_into(outcome, folder, plots, report, workers, meta)
    except BaseException:
        outcome.abandon()  # estimates still being computed: stopped, nothing outlives the run
        raise
    return [prep.out_dir / name for name in folder.names]


def _write_into(outcome: RunOutcome, folder: RunFolder, plots: bool, report: bool | None, workers, meta: dict) -> None:
    """:func:`write_outputs`' transaction: the tables (while the estimates finish), figures, summary last."""
    prep = outcome.prepared
    outputs = prep.file.scenario.outputs
    with folder:
        specs, order = [], []
        if plots and outputs.plots:
            from adaptrack.outputs.figures.registry import figure_names
            from adaptrack.outputs.plots import outcome_specs

            submitted = workers.submitted if workers is not None else set()  # already being drawn
            specs = outcome_specs(outcome, [key for key in outputs.plots if f"{key}.png" not in submitted])
            order = [f"{key}.png" for key in figure_names()]
            if workers is not None:  # drawn while the tables below are written
                workers.submit(specs)
        for name, result in outcome.results.items():  # rows computed as they are written
            header, rows = result.table()
            _table_file(folder.path(csv_name(outcome, name)), header, rows, outputs, {**meta, "controller": name})
        if outcome.main.diagnostics is not None:  # already sampled every 10 ms: not decimated further
            header, data = outcome.main.diagnostics.columns()
            path = folder.path(f"diagnostics{TABLE_FORMATS[outputs.format]}")
            atomic_write_bytes(
                path, encode_table(header, np.where(np.isfinite(data), data, np.nan), outputs.format, meta)
            )
        if outputs.lesson_csv:  # the lesson's own layout is a CSV whatever outputs.format says
            header, rows = lesson_table(outcome.main)
            every = decimation(len(rows), outputs.every)
            write_table_file(
                folder.path("lesson_results.csv"), header, rows, "csv", rows=None if outputs.every == 1 else every
            )
        report_on = (plots if report is None else report) and prep.file.scenario.outputs.report
        charts = None
        if report_on and workers is not None and workers.submitted:  # while the workers draw
            from adaptrack.outputs.report import packed_asset, report_figures

            charts = report_figures(outcome)
            for asset in ("plotly", "meshcat"):  # packed once per process, kept for the page
                packed_asset(asset)
        drawn = workers.collect() if workers is not None and workers.submitted else {}
        if order:
            if workers is not None:
                pngs = {name: drawn[name] for name in order if name in drawn}  # in the figures' order
            else:
                from adaptrack.outputs.render import png_bytes, render_matplotlib

                pngs = {spec.filename: png_bytes(render_matplotlib(spec)) for spec in specs}
            for filename, png in pngs.items():
                atomic_write_bytes(folder.path(filename), png)
        content = summary(outcome)  # waits for the integration-accuracy estimates
        if report_on:
            from adaptrack.outputs.report import SceneJob, write_run_report

            # the 3-D animation built by a worker meanwhile, when it was submitted (cli: on_result)
            write_run_report(
                outcome, folder.path("report.html"), content, scene=drawn.get(SceneJob.filename), figures=charts
            )
        content["manifest"] = folder.manifest()
        atomic_write_text(folder.path("summary.json"), json.dumps(content, indent=2) + "\n")
        folder.commit()


def shown_defaults(data: dict, prepared) -> dict:
    """What ``adaptrack show`` prints of the scenario (``model_dump`` of it): each default as it resolves, no ``null``.

    A field left unset whose default is computed (the output folder, a plant option such as
    MuJoCo's step, the adapted body) shows the value it resolves to (a plant's from its registry
    entry's ``defaults``); a field that does not apply (another plant's options, a payload never
    detached, no noise) is left out.
    """
    from adaptrack.engines.plants import plant_entries

    data["outputs"]["folder"] = str(prepared.out_dir)
    plant = data.get("plant") or {}
    entries = plant_entries()
    chosen = entries.get(plant.get("engine") or "pinocchio")
    own = set(chosen.options.model_fields) if chosen is not None and chosen.options is not None else set()
    for entry in entries.values():  # the options of the other plants do not apply
        for key in entry.options.model_fields if entry.options is not None else ():
            if key not in own:
                plant.pop(key, None)
    if chosen is not None and chosen.defaults is not None:
        for key, value in chosen.defaults(data).items():
            if plant.get(key) is None:
                plant[key] = value
    parameterization = (data.get("controller") or {}).get("parameterization") or {}
    names = list(prepared.controllers[0].parameter_names)
    if parameterization.get("kind") == "payload_only" and parameterization.get("body") is None and names:
        parameterization["body"] = names[0].split(".", 1)[0]

    def pruned(value):
        if isinstance(value, dict):
            return {k: pruned(v) for k, v in value.items() if v is not None}
        if isinstance(value, list):
            return [pruned(v) for v in value]
        return value

    return pruned(data)


def clipping_notes(outcome: RunOutcome) -> list[str]:
    """The terminal's notes on the controllers whose torque the plant clipped (samples per joint)."""
    notes = []
    for index, (name, result) in enumerate(outcome.results.items()):
        clipping = clipping_record(outcome.prepared.simulations[index], result)
        clipped = {j: c for j, c in clipping.get("samples_clipped", {}).items() if c}
        if clipped:
            joints = ", ".join(f"{j} {c}" for j, c in clipped.items())
            notes.append(
                f"{name}: torque clipped at the effort limits ({clipping['by']}), samples per joint: {joints} "
                f"(of {clipping['samples']})"
            )
    return notes


def estimate_notes(result) -> list[str]:
    """Notes on the final estimates: not a physical body, not identified by the run, V absent."""
    notes = []
    diag = result.diagnostics
    if diag is not None and diag.pseudo_inertia_min_eig is not None and diag.pseudo_inertia_min_eig.shape[0]:
        final = diag.pseudo_inertia_min_eig[-1]
        for body, value in zip(diag.bodies, final):
            if not value > 0:
                notes.append(
                    f"the final estimates of {body} are not a realizable rigid body "
                    f"(pseudo-inertia eigenvalue {value:.3g} < 0)"
                )
    if diag is not None and result.theta_hat is not None and diag.excited_rank < result.theta_hat.shape[1]:
        notes.append(
            f"the trajectory excites {diag.excited_rank} of the {result.theta_hat.shape[1]} adapted directions: "
            "the final estimates are not identified by this run (they need not approach the truth)"
        )
    if result.theta_hat is not None and result.V is None and result.V_note:
        notes.append(f"V not computed: {result.V_note}")
    return notes


def shown_parameters(result) -> list[int]:
    """Indices of the estimates the terminal shows: all up to 12, else the 10 farthest from the truth at the start."""
    p = result.theta_hat.shape[1]
    if p <= 12:
        return list(range(p))
    gap = np.abs(result.theta_true[-1] - result.theta_hat[0])
    return sorted(np.argsort(gap)[::-1][:10].tolist())
