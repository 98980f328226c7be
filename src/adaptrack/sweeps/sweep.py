"""Parameter sweeps: many variants of one scenario, run in parallel on Dask.

A sweep file names a base scenario and what to vary, as dotted paths like the command line's
``--set`` (``payloads.0.mass``, ``controller.gains.K_D.bandwidth``, ``seed``)::

    name: panda_payload_mass
    base: ../panda_payload.yaml          # relative to this file
    set:                                 # fixed overrides of every run
      simulation.duration: 10.0
    grid:                                # cartesian product (lists, or {linspace: [a, b, n]})
      payloads.0.mass: {linspace: [0.5, 4.0, 16]}
    monte_carlo:                         # and/or seeded random draws, `runs` per grid point
      seed: 0
      runs: 8
      vary:
        payloads.0.com.2: {uniform: [0.0, 0.08]}
    outputs:
      folder: out/sweeps/panda_payload_mass
      plots: [{x: payloads.0.mass, y: rmse_last5}]

Every run is ``load_scenario(base, overrides)`` -> ``prepare`` -> ``execute``, what
``adaptrack run`` does (without writing the per-run files, and without the diagnostics and the
integration-accuracy estimate, which the table does not use, unless the sweep's ``set`` turns
``outputs.diagnostics`` on), on a Dask worker. A run that
diverges, or whose variant does not validate, is recorded (``status``, ``message``) and the
sweep goes on. The results table (``results.csv``: one row per run, the varied values and per
controller ``rmse``, ``rmse_last5``, ``max_abs_error``, ``completed``) and the plots go to the
output folder. Floats are written with ``repr``, so they read back bit for bit.

The file format is documented key by key in ``docs/sweeps.md``; :func:`check_sweep` validates
every variant without running it (``adaptrack check SWEEP.yaml``).

By default the runs go to an in-process :class:`distributed.LocalCluster` with one
single-threaded worker process per core; ``scheduler`` connects to an existing cluster.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import os
import sys
import time as _time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError
from ruamel.yaml.error import YAMLError

from adaptrack.errors import AdaptrackError, ScenarioError
from adaptrack.io.atomic import atomic_write_text
from adaptrack.scenario.bounded_yaml import load_text, read_file
from adaptrack.sweeps.schema import (
    Linspace,
    RunSpec,
    Sweep,
)
from adaptrack.sweeps.table import (
    TableLog,
    columns_for,
    finished_rows,
    plot_table,
    read_table,
    row_cells,
    write_rows,
)

__all__ = [
    "RunSpec",
    "Sweep",
    "SweepFile",
    "check_outputs",
    "check_sweep",
    "expand",
    "load_sweep",
    "run_one",
    "run_sweep",
]


class SweepFile:
    """A validated sweep file and its path."""

    def __init__(self, path: Path, sweep: Sweep):
        self.path = path
        self.sweep = sweep

    @property
    def name(self) -> str:
        return self.sweep.name or self.path.stem

    @property
    def base(self) -> Path:
        base = Path(self.sweep.base).expanduser()
        return base if base.is_absolute() else (self.path.parent / base).resolve()

    def out_dir(self, override: str | Path | None = None) -> Path:
        if override is not None:
            return Path(override).expanduser().resolve()
        folder = self.sweep.outputs.folder
        if folder is None:
            return (Path.cwd() / "out" / "sweeps" / self.name).resolve()
        path = Path(folder).expanduser()
        return (path if path.is_absolute() else self.path.parent / path).resolve()


def load_sweep(path: str | Path) -> SweepFile:
    """Read and validate a sweep file strictly (unknown keys, types, ranges).

    Raises:
        ScenarioError: One line naming the file, the field and (when known) the line.
    """
    from adaptrack.scenario.files import field_error, plain_data

    path = Path(path).expanduser().resolve()
    data = read_file(path, "sweep file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: cannot read sweep file (not UTF-8: {exc.reason} at byte {exc.start})") from None
    try:
        document = load_text(text, str(path))
    except YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        raise ScenarioError(f"{where}: not valid YAML ({getattr(exc, 'problem', None) or exc})") from exc
    if not hasattr(document, "items"):
        raise ScenarioError(f"{path}: a sweep file must be a YAML mapping (base, set, grid, monte_carlo, outputs)")
    lines: dict[str, int] = {}
    raw = plain_data(document, "", lines)
    try:
        sweep = Sweep.model_validate(raw)
    except ValidationError as exc:
        error = max(
            exc.errors(), key=lambda e: (e["type"] in ("extra_forbidden", "missing", "value_error"), len(e["loc"]))
        )
        tags = ("list[", "dict[", "tuple[", "function-")
        loc = [str(p) for p in error["loc"] if not str(p).startswith(tags)]
        loc = [p for p in loc if p not in ("Linspace", "float", "int", "str", "bool")]
        field = ".".join(loc) or "(top level)"
        if error["type"] == "extra_forbidden":
            message = "unknown key"
        elif error["type"] == "missing":
            message = "required field is missing"
        else:
            message = error["msg"].removeprefix("Value error, ")
            if not isinstance(error.get("input"), dict | list):
                message += f" (got {error.get('input')!r})"
        raise field_error(path, field, message, lines) from None
    file = SweepFile(path, sweep)
    if not file.base.is_file():
        raise field_error(path, "base", f"scenario file not found: {file.base}", lines)
    return file


def _values(spec: list[Any] | Linspace) -> list[Any]:
    if isinstance(spec, Linspace):
        start, stop, num = spec.linspace
        return [float(v) for v in np.linspace(start, stop, int(num))]
    return list(spec)


def _override(key: str, value: Any) -> str:
    return f"{key}={json.dumps(value)}"  # JSON is YAML: apply_overrides parses it back exactly


def expand(sweep: Sweep) -> list[RunSpec]:
    """Every run of the sweep, in a fixed order (grid in row-major order, then the draws)."""
    grid_keys = list(sweep.grid)
    points = list(itertools.product(*(_values(sweep.grid[k]) for k in grid_keys))) or [()]
    mc = sweep.monte_carlo
    rng = np.random.default_rng(mc.seed) if mc else None
    fixed = [_override(k, v) for k, v in sweep.set.items()]
    runs: list[RunSpec] = []
    for point in points:
        for _ in range(mc.runs if mc else 1):
            values = dict(zip(grid_keys, point))
            if mc:
                assert rng is not None  # seeded with the Monte Carlo section
                values.update({key: dist.draw(rng) for key, dist in mc.vary.items()})
            overrides = fixed + [_override(k, v) for k, v in values.items()]
            runs.append(RunSpec(index=len(runs), values=values, overrides=overrides))
    return runs


#: What each run of a sweep leaves out unless the sweep sets it: the diagnostics and the
#: integration-accuracy estimate, which results.csv and the sweep's report do not use.
SWEEP_RUN_DEFAULT = "outputs.diagnostics=false"


def run_one(base: str, overrides: list[str]) -> dict:
    """Run one variant (this is the Dask task); never raises: failures become the row's status."""
    import warnings

    from adaptrack.errors import SimulationDiverged
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    started = _time.perf_counter()
    row: dict[str, Any] = {"status": "ok", "message": "", "complete": False}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # one thread: the sweep's own workers are its parallelism (a variant per worker);
            # only what the table uses: no diagnostics, no accuracy estimate (36 % of a run's
            # time), unless the sweep's own `set` asks for them (its overrides come after)
            outcome = prepare(load_scenario(base, [SWEEP_RUN_DEFAULT, *overrides])).execute(threads=1)
        for name, result in outcome.results.items():
            metrics = result.metrics(5.0)  # the column's name is the sweep schema's: always the last 5 s (or all)
            row[f"{name}.rmse"] = metrics.rmse
            row[f"{name}.rmse_last5"] = metrics.rmse_last
            row[f"{name}.max_abs_error"] = metrics.max_abs_error
            row[f"{name}.completed"] = result.completed
        row["complete"] = outcome.complete
        if outcome.diverged:
            row["status"] = "diverged"
            row["message"] = "; ".join(f"{name}: {exc}" for name, exc in outcome.diverged.items())
    except SimulationDiverged as exc:  # defensive: execute() keeps diverged runs itself
        row.update(status="diverged", message=str(exc))
    except AdaptrackError as exc:
        row.update(status="invalid", message=str(exc))
    except Exception as exc:  # a bug; keep the sweep going and say where
        last = traceback.extract_tb(exc.__traceback__)[-1]
        row.update(status="failed", message=f"{type(exc).__name__}: {exc} ({Path(last.filename).name}:{last.lineno})")
    row["wall_time"] = _time.perf_counter() - started
    row["worker_pid"] = os.getpid()
    return row


def local_cluster(workers: int | None = None):
    """An in-process Dask cluster of ``workers`` single-threaded worker processes (default: one per core).

    Listens on the loopback interface only; BLAS pools are kept at one thread per worker.
    """
    try:
        from distributed import LocalCluster
    except ImportError:
        raise AdaptrackError(
            "adaptrack sweep needs Dask: pip install 'dask[distributed]' (or adaptrack[sweep])"
        ) from None
    n = workers or os.cpu_count() or 1
    return LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        host="127.0.0.1",
        silence_logs=logging.ERROR,
        env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"},
    )


#: Seconds to wait for an existing scheduler (``--scheduler``) before giving up.
CONNECT_TIMEOUT = 10.0


def check_scheduler_address(address: str) -> None:
    """Refuse a ``--scheduler`` that is not a Dask address (``tcp://host:port``, ``tls://...``).

    Raises:
        AdaptrackError: One line naming the address and the expected form.
    """
    from distributed.comm.addressing import parse_address, parse_host_port

    form = "expected e.g. tcp://127.0.0.1:8786"
    try:
        scheme, location = parse_address(address, strict=False)
        if scheme in ("tcp", "tls", "ws", "wss", "ucx"):
            host, port = parse_host_port(location)
            if not host or not 0 < int(port) < 65536:
                raise ValueError("bad host or port")
        elif scheme != "inproc":
            raise ValueError(f"unknown protocol '{scheme}'")
    except (ValueError, TypeError) as exc:
        raise AdaptrackError(f"--scheduler {address!r}: not a Dask scheduler address ({exc}); {form}") from None


def _client(scheduler: str | None, workers: int | None):
    try:
        from distributed import Client
    except ImportError:
        raise AdaptrackError(
            "adaptrack sweep needs Dask: pip install 'dask[distributed]' (or adaptrack[sweep])"
        ) from None
    if scheduler:
        check_scheduler_address(scheduler)
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT), None
        except (OSError, ValueError, TypeError) as exc:  # refused, timed out, or not an address
            message = str(exc).splitlines()[0] if str(exc) else ""
            raise AdaptrackError(
                f"--scheduler {scheduler}: cannot connect to a Dask scheduler there "
                f"({type(exc).__name__}: {message}); nothing was run or written"
            ) from None
    cluster = local_cluster(workers)
    return Client(cluster), cluster


def run_sweep(
    sweep: Sweep,
    out_dir: str | Path,
    *,
    base_dir: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool | None = None,
    plots: bool = True,
    name: str = "sweep",
    resume: bool = False,
) -> list[dict]:
    """Run every variant on Dask; ``results.csv`` grows by one row per finished run.

    Each finished run is appended to ``results.csv`` at once (:class:`TableLog`), so an
    interrupted sweep (SIGINT, SIGTERM, a crash) keeps a consistent table of what finished, and
    ``sweep.json`` says ``"complete": false``. At the end the table is rewritten in run order,
    ``sweep.json`` is completed and the plots and ``report.html`` are drawn. A sweep that cannot
    start (its first variant invalid, no scheduler) leaves no folder.

    Args:
        sweep: The validated sweep.
        out_dir: Output folder.
        base_dir: Folder that ``sweep.base`` is relative to.
        scheduler: Address of an existing Dask scheduler; default: a local cluster.
        workers: Worker processes of the local cluster (default: one per core).
        progress: Show a tqdm bar (default: when stderr is a terminal).
        plots: Write the PNG plots and the sweep's ``report.html`` (:mod:`adaptrack.outputs.report`).
        name: The sweep's name (messages, sweep.json).
        resume: Keep the finished runs of an earlier, interrupted run of the same sweep in
            ``out_dir`` and run only the others (runs that ``failed`` are run again).

    Returns:
        The table: one dict per run, in run order (resumed rows as read back by
        :func:`read_table`).

    Raises:
        AdaptrackError: ``resume`` on a folder whose sweep.json or results.csv belongs to a
            different sweep.
    """
    base_path = Path(sweep.base).expanduser()
    base = str(base_path if base_path.is_absolute() else (Path(base_dir) / base_path).resolve())
    runs = expand(sweep)
    controllers = _check_first(base, runs[0])
    columns = columns_for(controllers, sweep.varied)
    fingerprint = hashlib.sha256(json.dumps([base, [r.overrides for r in runs]]).encode()).hexdigest()
    out = Path(out_dir)
    check_outputs(out, plots)
    kept = _resumable(out, fingerprint, columns, runs) if resume else {}
    todo = [r for r in runs if r.index not in kept]
    if progress is None:
        progress = sys.stderr.isatty()
    started = _time.perf_counter()
    # Connect first: a sweep that cannot start (no scheduler) leaves no folder behind.
    client, cluster = _client(scheduler, workers) if todo else (None, None)
    meta = {
        "name": name,
        "base": base,
        "runs": len(runs),
        "complete": False,
        "runs_sha256": fingerprint,
        "resumed": len(kept),
        "scheduler": scheduler or "local",
        "sweep": sweep.model_dump(mode="json"),
        "overrides": [r.overrides for r in runs],
    }
    rows: dict[int, dict] = {}
    log = None
    n_workers = 0
    try:
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out / "sweep.json", json.dumps(meta, indent=2) + "\n")
        log = TableLog(out / "results.csv", columns, [kept[i] for i in sorted(kept)])
        if todo:
            from distributed import as_completed

            assert client is not None  # connected above when there is work

            futures = client.map(run_one, [base] * len(todo), [r.overrides for r in todo], pure=False)
            index = {f.key: r.index for f, r in zip(futures, todo)}
            bar = None
            if progress:
                from tqdm import tqdm

                bar = tqdm(total=len(runs), initial=len(kept), desc=name, unit="run", file=sys.stderr)
            for future in as_completed(futures):
                i = index[future.key]
                try:
                    row = future.result()
                except Exception as exc:  # the worker died, or the task could not run
                    row = {"status": "failed", "message": f"{type(exc).__name__}: {exc}", "complete": False}
                rows[i] = {"run": i, **runs[i].values, **row}
                log.append(rows[i])
                if bar is not None:
                    bar.update(1)
                    bad = sum(1 for r in rows.values() if r["status"] != "ok")
                    if bad:
                        bar.set_postfix(not_ok=bad)
            if bar is not None:
                bar.close()
            n_workers = len(client.scheduler_info().get("workers", {}))
    finally:
        if log is not None:
            log.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    resumed = {
        int(r["run"]): {**r, "run": int(r["run"])} for r in read_table(out / "results.csv") if int(r["run"]) in kept
    }
    table = [rows[i] if i in rows else resumed[i] for i in sorted({*rows, *resumed})]
    cells = {**kept, **{i: row_cells(columns, row) for i, row in rows.items()}}
    write_rows(out / "results.csv", columns, [cells[i] for i in sorted(cells)])
    meta.update(
        {
            "complete": True,
            "workers": n_workers,
            "wall_time": _time.perf_counter() - started,
            "status": {s: sum(1 for r in table if r["status"] == s) for s in sorted({r["status"] for r in table})},
        }
    )
    atomic_write_text(out / "sweep.json", json.dumps(meta, indent=2) + "\n")
    if plots:
        plot_table(out, table, sweep)
        from adaptrack.sweeps.report import write_sweep_report

        write_sweep_report(
            out / "report.html", table, sweep.varied, name=name, meta=meta, monte_carlo=sweep.monte_carlo is not None
        )
    return table


def _resumable(out: Path, fingerprint: str, columns: list[str], runs: list[RunSpec]) -> dict[int, list[str]]:
    """Finished rows of an earlier run of this sweep in ``out`` (none if there is none).

    A table is kept only when it is provably this sweep's own: ``sweep.json`` is there, is this
    sweep's (its runs' fingerprint and count), and every row of ``results.csv`` is a run of this
    sweep (its index below the run count, once, with the run's own varied values), in the
    columns of this sweep. Anything else is refused with one line: resuming it would either
    rerun what finished or keep what never ran here.

    Raises:
        AdaptrackError: Naming the file and what does not prove it.
    """
    meta_path, table_path = out / "sweep.json", out / "results.csv"
    fresh = "use another --out or remove the folder to start anew"
    for path in (meta_path, table_path):
        if os.path.lexists(path) and not (path.is_file() and not path.is_symlink()):
            raise AdaptrackError(f"--resume: {path} is not a regular file; {fresh}")
    if not table_path.exists():
        return {}  # nothing finished: every run is run
    if not meta_path.exists():
        raise AdaptrackError(
            f"--resume: {table_path} has no sweep.json beside it, so nothing proves its rows are this sweep's; {fresh}"
        )
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise AdaptrackError(f"--resume: {meta_path} cannot be read ({exc}); {fresh}") from None
    if not isinstance(meta, dict):
        raise AdaptrackError(
            f"--resume: {meta_path} is not a sweep's record (a JSON {type(meta).__name__}, not an object); {fresh}"
        )
    if meta.get("runs_sha256") != fingerprint or meta.get("runs") != len(runs):
        raise AdaptrackError(f"--resume: {out} holds a different sweep (other base scenario or runs); {fresh}")
    try:
        rows = finished_rows(table_path, columns)
    except (OSError, ValueError) as exc:  # (UnicodeDecodeError is a ValueError)
        raise AdaptrackError(f"--resume: {table_path} cannot be read as this sweep's table ({exc}); {fresh}") from None
    if rows is None:
        raise AdaptrackError(f"--resume: {table_path} has other columns than this sweep; {fresh}")
    for index, cells in rows.items():
        if index >= len(runs):
            raise AdaptrackError(
                f"--resume: {table_path} has a row for run {index}, "
                f"but this sweep has {len(runs)} runs "
                f"(0 to {len(runs) - 1}); {fresh}"
            )
        for key, value in runs[index].values.items():
            if cells[columns.index(key)] != row_cells([key], {key: value})[0]:
                raise AdaptrackError(
                    f"--resume: {table_path}: run {index} has {key}={cells[columns.index(key)]}, but "
                    f"this sweep's run {index} has {key}={value!r}; {fresh}"
                )
    return {i: cells for i, cells in rows.items() if cells[columns.index("status")] != "failed"}


def check_outputs(out: Path, plots: bool) -> None:
    """The sweep's files may be written: each a regular file or a new path, the folder a folder.

    Raises:
        OutputError: Before any run (a device, a FIFO, a folder or a symbolic link in a file's place).
    """
    from adaptrack.io.paths import check_output_file, path_kind

    if os.path.lexists(out) and not out.is_dir():
        raise AdaptrackError(
            f"sweep output folder {out}: is {path_kind(out)}, not a folder; nothing was run or written"
        )
    for name in ("sweep.json", "results.csv", *(("report.html",) if plots else ())):
        check_output_file(out / name, "sweep output")


def _check_first(base: str, run: RunSpec) -> list[str]:
    """Validate the first variant here, so that a wrong key fails the sweep at once (exit 2).

    Returns:
        The names of its controllers (the columns of the results table).
    """
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    return [c.name for c in prepare(load_scenario(base, run.overrides)).controllers]


def check_sweep(file: SweepFile) -> tuple[int, Any]:
    """Validate every variant of a sweep as ``adaptrack check`` validates one scenario.

    Each variant's scenario is loaded with its overrides and prepared (robot, names, gains,
    parameterization resolved), nothing is simulated or written.

    Returns:
        ``(number of variants, the first variant's PreparedRun)``.

    Raises:
        ScenarioError: The first variant that does not validate, named by index and values,
            with the scenario's own one-line message.
    """
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    first = None
    runs = expand(file.sweep)
    for run in runs:
        try:
            prepared = prepare(
                load_scenario(file.base, run.overrides), optimize=False
            )  # check: no Fourier optimisation
        except AdaptrackError as exc:
            values = ", ".join(f"{k}={v!r}" for k, v in run.values.items())
            raise ScenarioError(f"{file.path}: variant {run.index} ({values}): {exc}") from None
        first = first or prepared
    return len(runs), first


#: Exit code of ``adaptrack sweep --strict`` when a run diverged, was invalid or failed.
EXIT_NOT_OK = 3


def main(args) -> int:
    """The ``adaptrack sweep`` command.

    ``adaptrack sweep SWEEP.yaml [--scheduler ADDRESS] [--workers N] [--out DIR] [--no-plots] [--resume] [--strict]``.
    """
    file = load_sweep(args.sweep)
    if args.workers is not None and args.workers < 1:
        raise AdaptrackError("--workers must be >= 1")
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)
    runs = expand(file.sweep)
    out = file.out_dir(args.out)
    if not args.quiet:
        where = args.scheduler or f"local cluster, {args.workers or os.cpu_count()} worker processes"
        print(f"sweep {file.name}: {len(runs)} runs of {file.base.name} on {where}", file=sys.stderr)
    try:
        table = run_sweep(
            file.sweep,
            out,
            base_dir=file.path.parent,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=None if not args.quiet else False,
            plots=not args.no_plots,
            name=file.name,
            resume=args.resume,
        )
    except OSError as exc:  # a full disk, a read-only folder: the table holds whole rows only (TableLog)
        reason = exc.strerror or str(exc)
        raise AdaptrackError(
            f"sweep {file.name}: cannot write to {out} ({reason}); results.csv holds whole rows of "
            "the runs that finished, `adaptrack sweep --resume` continues"
        ) from None
    status = {s: sum(1 for r in table if r["status"] == s) for s in sorted({r["status"] for r in table})}
    print(f"sweep {file.name}: {len(table)} runs: " + ", ".join(f"{n} {s}" for s, n in status.items()))
    for row in table:
        if row["status"] != "ok":
            print(
                f"  run {int(row['run'])} ({', '.join(f'{k}={row[k]}' for k in file.sweep.varied)}): "
                f"{row['status']}: {row['message']}"
            )
    print(f"wrote {out / 'results.csv'}")
    not_ok = sum(n for s, n in status.items() if s != "ok")
    if args.strict and not_ok:
        print(f"adaptrack: error: --strict: {not_ok} of {len(table)} runs did not finish ok", file=sys.stderr)
        return EXIT_NOT_OK
    return 0
