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

Every run is ``load_scenario(base, overrides)`` -> ``prepare`` -> ``execute``, exactly what
``adaptrack run`` does (without writing the per-run files), on a Dask worker. A run that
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
from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from .errors import AdaptrackError, ScenarioError
from .sweep_schema import (  # noqa: F401 (re-exported: the schema's names are adaptrack.sweep's)
    METRICS,
    Distribution,
    Linspace,
    MonteCarlo,
    PlotSpec,
    RunSpec,
    Sweep,
    SweepOutputs,
)
from .sweep_table import plot_table, read_table, write_table  # noqa: F401 (read_table: re-exported)

__all__ = ["RunSpec", "Sweep", "SweepFile", "check_sweep", "expand", "load_sweep", "run_one", "run_sweep"]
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
    from .scenario import field_error, plain_data

    path = Path(path).expanduser().resolve()
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read sweep file ({getattr(exc, 'strerror', None) or exc})") from exc
    yaml = YAML(typ="rt")
    yaml.version = (1, 2)
    try:
        document = yaml.load(text)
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
        error = max(exc.errors(), key=lambda e: (e["type"] in ("extra_forbidden", "missing", "value_error"), len(e["loc"])))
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
    runs = []
    for point in points:
        for _ in range(mc.runs if mc else 1):
            values = dict(zip(grid_keys, point))
            if mc:
                values.update({key: dist.draw(rng) for key, dist in mc.vary.items()})
            overrides = fixed + [_override(k, v) for k, v in values.items()]
            runs.append(RunSpec(index=len(runs), values=values, overrides=overrides))
    return runs


def run_one(base: str, overrides: list[str]) -> dict:
    """Run one variant (this is the Dask task); never raises: failures become the row's status."""
    import warnings

    from .errors import SimulationDiverged
    from .runner import prepare
    from .scenario import load_scenario

    started = _time.perf_counter()
    row: dict[str, Any] = {"status": "ok", "message": "", "complete": False}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            outcome = prepare(load_scenario(base, overrides)).execute()
        for name, result in outcome.results.items():
            metrics = result.metrics()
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
        raise AdaptrackError("adaptrack sweep needs Dask: pip install 'dask[distributed]' (or adaptrack[sweep])") from None
    n = workers or os.cpu_count() or 1
    return LocalCluster(
        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1",
        silence_logs=logging.ERROR,
        env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"},
    )


#: Seconds to wait for an existing scheduler (``--scheduler``) before giving up.
CONNECT_TIMEOUT = 10.0


def _client(scheduler: str | None, workers: int | None):
    try:
        from distributed import Client
    except ImportError:
        raise AdaptrackError("adaptrack sweep needs Dask: pip install 'dask[distributed]' (or adaptrack[sweep])") from None
    if scheduler:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT), None
        except (OSError, ValueError, TypeError) as exc:  # refused, timed out, or not an address
            raise AdaptrackError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler there "
                                 f"({type(exc).__name__}: {exc}); nothing was run or written") from None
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
) -> list[dict]:
    """Run every variant on Dask and write ``results.csv``, ``sweep.json``, the plots and ``report.html``.

    Args:
        sweep: The validated sweep.
        out_dir: Output folder.
        base_dir: Folder that ``sweep.base`` is relative to.
        scheduler: Address of an existing Dask scheduler; default: a local cluster.
        workers: Worker processes of the local cluster (default: one per core).
        progress: Show a tqdm bar (default: when stderr is a terminal).
        plots: Write the PNG plots and the sweep's ``report.html`` (:mod:`adaptrack.report`).

    Returns:
        The table: one dict per run, in run order.
    """
    base = Path(sweep.base).expanduser()
    base = str(base if base.is_absolute() else (Path(base_dir) / base).resolve())
    runs = expand(sweep)
    _check_first(base, runs[0])
    out = Path(out_dir)  # created only once there is a table to write: a sweep that does not start leaves nothing
    if progress is None:
        progress = sys.stderr.isatty()
    started = _time.perf_counter()
    client, cluster = _client(scheduler, workers)
    rows: list[dict | None] = [None] * len(runs)
    try:
        from distributed import as_completed

        futures = client.map(run_one, [base] * len(runs), [r.overrides for r in runs], pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(runs), desc=name, unit="run", file=sys.stderr)
        for future in as_completed(futures):
            i = index[future.key]
            try:
                row = future.result()
            except Exception as exc:  # the worker died, or the task could not run
                row = {"status": "failed", "message": f"{type(exc).__name__}: {exc}", "complete": False}
            rows[i] = {"run": i, **runs[i].values, **row}
            if bar is not None:
                bar.update(1)
                bad = sum(1 for r in rows if r is not None and r["status"] != "ok")
                if bad:
                    bar.set_postfix(not_ok=bad)
        if bar is not None:
            bar.close()
        n_workers = len(client.scheduler_info().get("workers", {}))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    table = [r for r in rows if r is not None]
    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "results.csv", table, sweep.varied)
    meta = {
        "name": name, "base": base, "runs": len(table), "workers": n_workers,
        "scheduler": scheduler or "local", "wall_time": _time.perf_counter() - started,
        "status": {s: sum(1 for r in table if r["status"] == s) for s in sorted({r["status"] for r in table})},
        "sweep": sweep.model_dump(mode="json"), "overrides": [r.overrides for r in runs],
    }
    (out / "sweep.json").write_text(json.dumps(meta, indent=2) + "\n")
    if plots:
        plot_table(out, table, sweep)
        from .report import write_sweep_report

        write_sweep_report(out / "report.html", table, sweep.varied, name=name, meta=meta,
                           monte_carlo=sweep.monte_carlo is not None)
    return table


def _check_first(base: str, run: RunSpec) -> None:
    """Validate the first variant here, so that a wrong key fails the sweep at once (exit 2)."""
    from .runner import prepare
    from .scenario import load_scenario

    prepare(load_scenario(base, run.overrides))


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
    from .runner import prepare
    from .scenario import load_scenario

    first = None
    runs = expand(file.sweep)
    for run in runs:
        try:
            prepared = prepare(load_scenario(file.base, run.overrides))
        except AdaptrackError as exc:
            values = ", ".join(f"{k}={v!r}" for k, v in run.values.items())
            raise ScenarioError(f"{file.path}: variant {run.index} ({values}): {exc}") from None
        first = first or prepared
    return len(runs), first


def main(args) -> int:
    """``adaptrack sweep SWEEP.yaml [--scheduler ADDRESS] [--workers N] [--out DIR] [--no-plots]``."""
    file = load_sweep(args.sweep)
    if args.workers is not None and args.workers < 1:
        raise AdaptrackError("--workers must be >= 1")
    runs = expand(file.sweep)
    out = file.out_dir(args.out)
    if not args.quiet:
        where = args.scheduler or f"local cluster, {args.workers or os.cpu_count()} worker processes"
        print(f"sweep {file.name}: {len(runs)} runs of {file.base.name} on {where}", file=sys.stderr)
    table = run_sweep(file.sweep, out, base_dir=file.path.parent, scheduler=args.scheduler, workers=args.workers,
                      progress=None if not args.quiet else False, plots=not args.no_plots, name=file.name)
    status = {s: sum(1 for r in table if r["status"] == s) for s in sorted({r["status"] for r in table})}
    print(f"sweep {file.name}: {len(table)} runs: " + ", ".join(f"{n} {s}" for s, n in status.items()))
    for row in table:
        if row["status"] != "ok":
            print(f"  run {row['run']} ({', '.join(f'{k}={row[k]}' for k in file.sweep.varied)}): {row['status']}: {row['message']}")
    print(f"wrote {out / 'results.csv'}")
    return 0
