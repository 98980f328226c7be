"""The ``adaptrack`` command line.

Subcommands: ``run``, ``check``, ``show``, ``robots``, ``scenarios``, ``init``, ``sweep``,
``native``, ``engines``, ``export``, ``identify``. A ``SCENARIO`` argument is a file or the name of a bundled scenario
(``lesson``). Exit codes: 0 ok, 2 bad input (one line
naming file, field and allowed values; never a traceback), 3 simulation diverged (time,
quantity and joint named; what was computed so far is written and marked incomplete),
1 internal error.
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import traceback
from pathlib import Path

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2, like every other bad input
        self.exit(EXIT_BAD_INPUT, f"adaptrack: error: {message} (see '{self.prog} --help')\n")


def _parser() -> argparse.ArgumentParser:
    from adaptrack.cli.options import add_run_options

    parser = _Parser(prog="adaptrack", description="Slotine-Li adaptive control of URDF arms.")
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    run = sub.add_parser("run", help="run a scenario and write CSV, summary and plots")
    run.add_argument("scenario", type=Path, help="a scenario file, or a bundled name (`adaptrack scenarios`)")
    add_run_options(run)

    check = sub.add_parser(
        "check",
        help="validate a scenario (and the run's options), or a sweep file and each of its variants, without running",
    )
    check.add_argument("scenario", type=Path)
    add_run_options(check)

    show = sub.add_parser(
        "show", help="print the scenario with every default as it resolves (fields that do not apply left out)"
    )
    show.add_argument("scenario", type=Path)
    show.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")

    sub.add_parser("robots", help="list the bundled and example-robot-data arms")
    sub.add_parser("scenarios", help="list the bundled scenarios and sweeps (run one by name)")
    init = sub.add_parser("init", help="copy a bundled scenario (and the bundled URDF it uses) for editing")
    init.add_argument("name", help="a bundled scenario or sweep name (`adaptrack scenarios`)")
    init.add_argument("folder", nargs="?", type=Path, default=Path("."), help="destination (default: here)")

    sweep = sub.add_parser("sweep", help="run a parameter sweep of a scenario on Dask (see adaptrack.sweeps.sweep)")
    sweep.add_argument("sweep", type=Path)
    sweep.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="existing Dask scheduler (default: local cluster)"
    )
    sweep.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    sweep.add_argument("--out", type=Path, default=None, help="output folder (overrides outputs.folder)")
    sweep.add_argument("--no-plots", action="store_true", help="skip the PNG plots and report.html")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.add_argument(
        "--resume",
        action="store_true",
        help="keep the finished runs of an interrupted sweep in the output folder, run the others",
    )
    sweep.add_argument("--strict", action="store_true", help="exit 3 when any run diverged, was invalid or failed")
    native = sub.add_parser("native", help="status of the native loop (adaptrack.engines.native); --build compiles it")
    native.add_argument("--build", action="store_true", help="compile it now if it is not built (about 10 s of CPU)")
    sub.add_parser("engines", help="the simulation engines and whether each is usable here")
    export = sub.add_parser("export", help="the scenario's controllers as a C++ library package (docs/deploy.md)")
    export.add_argument("scenario", type=Path, help="a scenario file, or a bundled name (`adaptrack scenarios`)")
    export.add_argument("--out", type=Path, required=True, help="the package folder (new, or a former export)")
    export.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    export.add_argument("--build", action="store_true", help="also compile the library (build/)")
    from adaptrack.identify.command import add_identify_parser

    add_identify_parser(sub)  # its arguments live next to the command (adaptrack.identify.command)
    return parser


#: BLAS libraries' thread-count variables that the command line sets to 1 unless already set.
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _single_threaded_blas() -> None:
    """One BLAS thread, unless the user chose otherwise.

    The toolkit's matrices are small (at most a few hundred columns: regressor stacks, Gram
    matrices), where threads only add synchronisation; on a machine whose cores are shared they
    spin against other processes: the QR of a Panda run's stacked regressor (14000 x 77) took
    3.3 s with OpenBLAS's default threads and 0.1 s on one, measured side by side on the
    project's 2-core machine under load. Must run before NumPy is imported, hence here.
    """
    for variable in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(variable, "1")


def _install_signal_handlers() -> dict:
    """SIGTERM and SIGHUP end a run like Ctrl-C does: cleanup (staging folder, viewer) runs."""
    from adaptrack.outputs.run_folder import install_signal_handlers

    return install_signal_handlers()


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    _single_threaded_blas()
    args = _parser().parse_args(argv)
    if args.version:
        from importlib.metadata import version

        print(f"adaptrack {version('adaptrack')}")
        return EXIT_OK
    if args.command is None:
        _parser().print_help()
        return EXIT_BAD_INPUT
    import signal

    from adaptrack.errors import AdaptrackError

    previous_handlers = {}
    try:
        if args.command in ("run", "sweep", "native", "identify"):  # (native --build: its compiler stops with it)
            previous_handlers = _install_signal_handlers()
        if args.command in ("run", "sweep"):  # a bad ADAPTRACK_NATIVE fails before any work
            from adaptrack.engines.native import mode

            mode()
        code = {
            "run": _run,
            "check": _check,
            "show": _show,
            "robots": _robots,
            "sweep": _sweep,
            "native": _native,
            "scenarios": _scenarios,
            "init": _init,
            "engines": _engines,
            "export": _export,
            "identify": _identify,
        }[args.command](args)
        return code
    except AdaptrackError as exc:
        print(f"adaptrack: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # e.g. `adaptrack run ... | head`: the reader left, not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", 2)
        print(f"adaptrack: interrupted ({_signal_name(signum)})", file=sys.stderr)
        return 128 + signum
    except Exception:  # an internal error is a bug: show everything
        print("adaptrack: internal error (please report):", file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL
    finally:
        if "adaptrack.outputs.run_folder" in sys.modules:  # a signal may have come before a folder's try
            sys.modules["adaptrack.outputs.run_folder"].abort_open_folders()
        for signum, handler in previous_handlers.items():
            # As the program (argv None): the run has ended, its folder committed or left as it
            # was; a signal from now on has nothing to interrupt and must not turn the exit into
            # a death by signal during interpreter shutdown. Called in-process: as before.
            signal.signal(signum, signal.SIG_IGN if argv is None else handler)


def _identify(args) -> int:
    from adaptrack.identify.command import identify_command

    return identify_command(args)


def _signal_name(signum: int) -> str:
    import signal

    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _load(args, optimize: bool = True):
    from adaptrack.bundled import resolve_scenario
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    path = resolve_scenario(args.scenario)
    file = load_scenario(path, args.overrides)
    if getattr(args, "plots", False) and not getattr(args, "no_plots", False) and not file.scenario.outputs.plots:
        from adaptrack.outputs.figures.registry import figure_names

        file = load_scenario(path, [*args.overrides, f"outputs.plots=[{','.join(figure_names())}]"])
    return prepare(file, getattr(args, "out", None), optimize=optimize)


def _export(args) -> int:
    """``adaptrack export SCENARIO --out DIR [--build]``: the C++ package (adaptrack.deploy)."""
    from adaptrack.deploy.package import export_command

    print("\n".join(export_command(_load(args), args.out, args.build)))
    return EXIT_OK


def _deferred_note(prepared) -> str | None:
    """The line ``check`` prints when it did not run a Fourier optimisation (``None`` otherwise)."""
    info = getattr(prepared.trajectory, "optimization", None)
    if not info or not info.get("deferred"):
        return None
    opt = prepared.file.scenario.trajectory.optimize
    return (
        f"note: trajectory.optimize not run by check (run optimises the Fourier coefficients: "
        f"at most {opt.iterations} evaluations, time budget {opt.time_budget:g} s); checked with its starting guess"
    )


def _native(args) -> int:
    import time

    from adaptrack.engines import native

    if args.build:
        started = time.perf_counter()
        path, built = native.build()
        native.bridge(wait=True)  # and load it: the layout check against this Pinocchio
        if built:
            print(f"built and loaded {path} ({time.perf_counter() - started:.1f} s)")
        else:
            print(f"already built: loaded {path} (sha256 verified)")
        return EXIT_OK
    for key, value in native.status().items():
        print(f"{key}: {value}")
    return EXIT_OK


def _is_sweep_file(path: Path) -> bool:
    """A sweep file has a top-level ``base`` (the scenario schema has no such key)."""
    from adaptrack.scenario.bounded_yaml import load_text, read_file

    try:
        data = load_text(read_file(path).decode("utf-8"), str(path), typ="safe")
    except Exception:  # unreadable, not YAML or beyond the limits: the scenario loader says so properly
        return False
    return isinstance(data, dict) and "base" in data


def _check_sweep(args, path: Path) -> int:
    from adaptrack.sweeps.sweep import check_outputs, check_sweep, load_sweep

    if args.overrides:
        raise _bad(f"{path}: --set does not apply to a sweep file (put fixed overrides in its 'set:')")
    file = load_sweep(path)
    count, first = check_sweep(file)
    check_outputs(file.out_dir(args.out), plots=not args.no_plots)  # what `sweep` checks before its first run
    for message in first.warnings:
        print(f"warning: {message}", file=sys.stderr)
    names = ", ".join(c.name for c in first.controllers)
    print(
        f"{file.path}: ok ({count} variants of {file.base.name}, each valid; {first.robot.name}, "
        f"{first.robot.nv} DOF; controllers: {names}; output folder {file.out_dir()})"
    )
    return EXIT_OK


def _engines(args) -> int:
    from adaptrack.engines import available_engines

    rows = available_engines()
    width = max(len(r.name) for r in rows)
    for r in rows:
        print(f"{r.name:<{width}}  {'usable' if r.usable else f'not usable: {r.reason}'}  ({r.description})")
    return EXIT_OK


def _run_option_warnings(args, prepared) -> list[str]:
    from adaptrack.cli.options import check_run_options

    return check_run_options(args, prepared)


def _check(args) -> int:
    from adaptrack.bundled import bundled_dir, resolve_scenario
    from adaptrack.outputs.run_outputs import open_run_folder

    bare = not args.scenario.exists() and args.scenario.name == str(args.scenario)
    bare_sweep = bare and (bundled_dir("scenarios") / "sweeps" / f"{args.scenario}.yaml").is_file()
    path = resolve_scenario(args.scenario, "sweep" if bare_sweep else "scenario")
    if _is_sweep_file(path):
        return _check_sweep(args, path)
    prepared = _load(args, optimize=False)
    for message in prepared.warnings + _run_option_warnings(args, prepared):
        print(f"warning: {message}", file=sys.stderr)
    # writable, not a file, room enough: what run checks first
    open_run_folder(prepared, plots=not args.no_plots, report=not (args.no_plots or args.no_report)).abort()
    names = ", ".join(c.name for c in prepared.controllers)
    print(f"{prepared.file.path}: ok ({prepared.robot.name}, {prepared.robot.nv} DOF; controllers: {names})")
    note = _deferred_note(prepared)
    if note:
        print(note)
    return EXIT_OK


def _show(args) -> int:
    from ruamel.yaml import YAML

    prepared = _load(args)
    from adaptrack.outputs.run_outputs import shown_defaults

    data = shown_defaults(prepared.file.scenario.model_dump(mode="json"), prepared)
    data["name"] = prepared.file.name
    data["resolved"] = {
        "scenario": str(prepared.file.path),
        "urdf": str(prepared.robot.urdf_path),
        "locked_joints": list(prepared.robot.locked_joints),
        "joints": list(prepared.robot.joint_names),
        "end_effector": prepared.robot.end_effector,
        "adapted_parameters": list(prepared.controllers[0].parameter_names),
        "output_folder": str(prepared.out_dir),
    }
    yaml = YAML()
    yaml.default_flow_style = None
    buffer = io.StringIO()
    yaml.dump(data, buffer)
    print(buffer.getvalue(), end="")
    return EXIT_OK


def _robots(args) -> int:
    from adaptrack.model.robots import available_robots

    rows = available_robots()
    width = max(len(r.name) for r in rows)
    print(f"{'name':<{width}}  dof  {'source':<18}  description")
    for r in rows:
        note = r.description if r.status == "ok" else f"{r.description} -- {r.status}"
        dof = str(r.dof) if r.status == "ok" else "-"
        print(f"{r.name:<{width}}  {dof:>3}  {r.source:<18}  {note}")
    return EXIT_OK


def _scenarios(args) -> int:
    from adaptrack.bundled import bundled_scenarios

    rows = bundled_scenarios()
    width = max(len(r.name) for r in rows)
    robot_width = max(len(r.robot) for r in rows)
    print(f"{'name':<{width}}  {'kind':<8}  {'robot':<{robot_width}}  description")
    for r in rows:
        print(f"{r.name:<{width}}  {r.kind:<8}  {r.robot:<{robot_width}}  {r.description}")
    print(f"\n(in {rows[0].path.parent}; `adaptrack run NAME` runs one, `adaptrack init NAME` copies one)")
    return EXIT_OK


def _init(args) -> int:
    from adaptrack.bundled import bundled_scenarios, init_scenario

    written = init_scenario(args.name, args.folder)
    for path in written:
        print(f"wrote {path}")
    sweep = args.name in {e.name for e in bundled_scenarios() if e.kind == "sweep"}
    out = f"out/sweeps/{written[0].stem}" if sweep else f"out/{written[0].stem}"
    print(
        f"edit it, then: adaptrack {'sweep' if sweep else 'run'} {written[0]} (writes {out}/, "
        f"not the bundled {args.name}'s out folder)"
    )
    return EXIT_OK


def _progress_factory(quiet: bool):
    """A tqdm progress bar on a terminal, shown only for runs longer than about a second."""
    if quiet or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bars: dict[str, tqdm] = {}

    def progress(name: str, done: int, total: int) -> None:
        bar = bars.get(name)
        if bar is None:
            bar = bars[name] = tqdm(total=total, desc=name, unit="step", delay=1.0, leave=False, file=sys.stderr)
        bar.update(done - bar.n)

    def close() -> None:
        for bar in bars.values():
            bar.close()

    return progress, close


def _run(args) -> int:
    from adaptrack.outputs.workers import PlotWorkers

    # Forked first, so that they import matplotlib while this process loads and runs the
    # scenario; ended with the run, whatever ends it.
    with PlotWorkers(0) if args.no_plots else PlotWorkers.for_figures(PlotWorkers.MAX_WORKERS) as workers:
        from adaptrack.outputs.run_outputs import open_run_folder, write_outputs

        prepared = _load(args)  # every check happens before anything runs or is written
        if not prepared.file.scenario.outputs.plots and (args.no_report or not prepared.file.scenario.outputs.report):
            workers.close()  # nothing to draw (the report's 3-D scene is built by a worker)
        for message in prepared.warnings + _run_option_warnings(args, prepared):
            print(f"warning: {message}", file=sys.stderr)
        folder = open_run_folder(prepared, plots=not args.no_plots, report=not (args.no_plots or args.no_report))
        progress, close = _progress_factory(args.quiet)
        report = not (args.no_plots or args.no_report) and prepared.file.scenario.outputs.report
        try:
            outcome = prepared.execute(
                progress,
                workers.on_result(prepared, scene=report),
                settle=False,  # estimates: while writing
                threads=args.threads,
            )
        except BaseException:
            folder.abort()
            raise
        finally:
            close()
        written = write_outputs(
            outcome,
            plots=not args.no_plots,
            report=not (args.no_plots or args.no_report),
            folder=folder,
            workers=workers if workers.count else None,
        )
    _print_summary(outcome)
    if not args.quiet:
        print(f"wrote {len(written)} files to {prepared.out_dir}")
    if outcome.diverged:
        for exc in outcome.diverged.values():
            print(f"adaptrack: error: {exc} (run incomplete; partial results kept)", file=sys.stderr)
        return EXIT_DIVERGED
    if args.viz or args.html:
        from adaptrack.cli.viz import visualize

        visualize(outcome, args)
    return EXIT_OK


def _sweep(args) -> int:
    from adaptrack.bundled import resolve_scenario
    from adaptrack.sweeps.sweep import main as sweep_main

    args.sweep = resolve_scenario(args.sweep, "sweep")
    return sweep_main(args)


def _bad(message: str):
    from adaptrack.errors import AdaptrackError

    return AdaptrackError(message)


def _print_summary(outcome) -> None:
    from adaptrack.outputs.run_outputs import (
        clipping_notes,
        estimate_notes,
        phase_table,
        recovery_threshold,
        shown_parameters,
    )
    from adaptrack.sim.accuracy import controller_status
    from adaptrack.sim.results import RMSE_DEFINITION

    main = outcome.main
    main_name = outcome.prepared.controllers[0].name
    stopped = outcome.diverged.get(main_name)
    if stopped is not None:  # the same instant as the error line: where the state stopped being finite
        simulated = (
            f"diverged at t = {stopped.time:g} s (finite samples kept to {main.time[-1] if main.time.size else 0:g} s)"
        )
    else:
        simulated = f"{main.time[-1] if main.time.size else 0:g} s simulated"
    print(
        f"scenario {outcome.prepared.file.name}: {outcome.prepared.robot.name}, "
        f"{simulated} in {outcome.wall_time:.2f} s"
    )
    if stopped is None:
        print(f"Tracking RMSE: {main.metrics().rmse:.6f} rad")
    else:  # an RMSE of a diverged run means nothing (it may read 1e26): none is printed
        print("Tracking RMSE: none (the run diverged)")
    if main.theta_hat is not None and 0 < main.theta_hat.shape[1] <= 6:
        names = ", ".join(n.split(".")[-1] if n.count(".") == 0 else n for n in main.parameter_names)
        values = ", ".join(f"{v:.6f}" for v in main.theta_hat[-1])
        print(f"Final estimates [{names}]: [{values}]")
    print()
    window = main.metrics().window
    last = f"last {window:g} s [rad]"
    width = max(15, len(last))
    print(f"{'controller':<18} {'RMSE [rad]':>12} {last:>{width}} {'max |e| [rad]':>14} {'tau RMS [N m]':>14}  status")
    reasons = []
    for name, result in outcome.results.items():
        m = result.metrics()
        status, reason = controller_status(result, name in outcome.diverged)
        effort = result.effort()["torque_rms"]
        if status == "diverged":
            print(f"{name:<18} {'-':>12} {'-':>{width}} {'-':>14} {'-':>14}  DIVERGED")
        else:
            print(
                f"{name:<18} {m.rmse:>12.6f} {m.rmse_last:>{width}.6f} {m.max_abs_error:>14.6f} {effort:>14.4g}  "
                f"{'ok' if status == 'ok' else status.upper()}"
            )
        if reason and status != "diverged":
            reasons.append(f"  {name}: {status}: {reason}")
    short = f"; the run is short: last {window:g} s is its last half" if window < 5.0 else ""
    print(f"  ({RMSE_DEFINITION.split(';')[0]}{short})")
    for line in reasons:
        print(line)
    if main.event_times:
        recovery_rule = recovery_threshold(outcome.prepared)
        print(f"\nPer payload phase (every controller; recovery: {recovery_rule['rule']}):")
        for name, result in outcome.results.items():
            if name in outcome.diverged:
                print(f"  {name:<18} diverged: no per-phase metrics")
                continue
            recovery = {round(r["t_event"], 9): r for r in result.recovery_times(recovery_rule["threshold"])}
            for row in phase_table(outcome, result):
                line = (
                    f"  {name:<18} {row['t_start']:7.3f} - {row['t_end']:7.3f} s: RMSE {row['rmse']:.6f}, "
                    f"last 2 s {row['rmse_last2']:.6f} rad, tau RMS {row['torque_rms']:.4g} N m"
                )
                event = recovery.get(round(row["t_start"], 9))
                if event is not None:
                    line += (
                        f", recovered in {event['recovery_time']:.3f} s" if event["recovered"] else ", not recovered"
                    )
                print(line)
    for note in clipping_notes(outcome) + estimate_notes(main):
        print(f"note: {note}")
    for name, result in outcome.results.items():
        warning = (result.integration or {}).get("warning")
        if warning:
            print(f"warning: {name}: {warning}", file=sys.stderr)
    if main.theta_hat is not None and main.theta_hat.shape[0]:
        index = shown_parameters(main)
        phased = len(main.event_times) > 0
        true_head = "true (last phase)" if phased else "true"
        print(f"\n{'parameter':<28} {true_head:>{len(true_head) if phased else 12}} {'initial':>12} {'final':>12}")
        for i in index:
            print(
                f"{main.parameter_names[i]:<28} {main.theta_true[-1, i]:>{len(true_head) if phased else 12}.6g} "
                f"{main.theta_hat[0, i]:>12.6g} {main.theta_hat[-1, i]:>12.6g}"
            )
        if len(index) < main.theta_hat.shape[1]:
            print(f"  ({main.theta_hat.shape[1] - len(index)} more in summary.json)")
        if phased:
            print("  (the truth of every payload phase: summary.json parameters.<name>.true_by_phase)")


if __name__ == "__main__":
    sys.exit(main())
