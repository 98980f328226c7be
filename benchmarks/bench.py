"""adaptrack benchmarks (issue 7): ``python benchmarks/bench.py [--quick] [--skip-sweep] [--with-numpy]``.

Prints a table and writes ``benchmarks/results.json``. The machine may be shared and noisy, so
every comparison alternates its two sides within this one run and reports medians:

a. the lesson end to end: adaptrack's runner on ``scenarios/lesson.yaml`` (load, prepare, run,
   write CSVs and summary.json, *no plots*) against the lesson's plain NumPy program
   (``lesson_numpy.py``: simulate, RMSE, write its CSV, no plots);
b. one step of the bundled scenarios' adaptive controller (lesson_link, two_link_planar, ur5,
   panda; continuous RK4, and sampled at 1 kHz) against its kernel floor: the Pinocchio calls
   the step needs, called from Python on the run's states in an unrolled loop with nothing
   else (continuous: 4 stages x (the controller's plan + aba); sampled at 1 kHz: one controller
   evaluation + 4 aba). Plans: 2 computeJointTorqueRegressor, or for one adapted body
   2 rnea + 2 jointBodyRegressor + computeJointJacobian (see adaptrack.engines.compiled). Timed: the
   default engine (``auto``: the native engine, adaptrack.engines.native, built first if needed),
   its step split into Pinocchio's C++ calls and the rest of the loop;
c. latency of one SlotineLi.evaluate on Panda (panda_payload's controller): median and p99;
d. real-time factor of Panda with its payload (panda_payload.yaml, main controller), 20 s at 1 kHz;
e. a 16-run sweep on running local Dask clusters of 1 and 2 workers (needs dask[distributed]);
f. whole ``adaptrack`` processes (issue 16): time to the first simulated step, ``run
   panda_payload`` with and without plots against the sum of its two bare loops, ``run lesson``
   against the seed's Python program with its CSV and plots; medians of >= 5 fresh processes;
g. the real-time factor of every bundled scenario's controller under test (each law, plant
   option and mode), against >= 10x for the two-link arm and >= 5x for Panda.

``--with-numpy`` also times the reference engine (``engine="reference"``, the NumPy loop) in b
and d, interleaved with the default one. c times the controller's own update (its NumPy
equations: controllers are not accelerated, engines are).
``--no-native`` runs everything with ``ADAPTRACK_NATIVE=off`` (the reference engine).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SCENARIOS = ROOT / "scenarios"
sys.path.insert(0, str(HERE))

import lesson_numpy  # noqa: E402

from adaptrack.engines.compiled import workspace_for  # noqa: E402
from adaptrack.outputs.run_outputs import write_outputs  # noqa: E402
from adaptrack.scenario.files import load_scenario  # noqa: E402
from adaptrack.scenario.runner import prepare  # noqa: E402

TARGETS = {
    "lesson_ratio_max": 1.0,
    "step_over_floor_max": 1.5,
    "update_median_us_max": 30.0,
    "panda_rtf_min": 10.0,
    "sweep_speedup_min": 1.8,
}

STEP_CASES = {  # robot -> (scenario, overrides): the adaptive controller of each bundled scenario
    "lesson_link": ("lesson.yaml", []),
    "two_link_planar": ("two_link.yaml", []),
    "ur5": ("ur5_payload.yaml", []),
    "panda": ("panda_payload.yaml", []),
    # Sampled digital control at 1 kHz (= dt): per step one controller evaluation (Euler
    # adaptation over the period), then the plant's four RK4 stages under the held torque.
    "two_link_planar sampled 1 kHz": ("two_link.yaml", ["simulation.mode=sampled", "simulation.control_rate=1000"]),
    "panda sampled 1 kHz": ("panda_payload.yaml", ["simulation.mode=sampled", "simulation.control_rate=1000"]),
}


def median(values):
    return float(statistics.median(values))


def _prepared(name, overrides):
    return prepare(load_scenario(SCENARIOS / name, ["compare=[]", *overrides]))


# -- a. lesson end to end -------------------------------------------------------------------------


def bench_lesson(reps: int) -> dict:
    adaptrack_times, numpy_times, run_times = [], [], []
    rmse = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(reps):
            started = time.perf_counter()
            prepared = prepare(load_scenario(SCENARIOS / "lesson.yaml"), Path(tmp) / "adaptrack")
            outcome = prepared.execute()
            write_outputs(outcome, plots=False)
            adaptrack_times.append(time.perf_counter() - started)
            run_times.append(outcome.wall_time)
            rmse["adaptrack"] = outcome.main.metrics().rmse
            started = time.perf_counter()
            rmse["numpy"], _ = lesson_numpy.run(tmp)
            numpy_times.append(time.perf_counter() - started)
    a, b = median(adaptrack_times), median(numpy_times)
    return {
        "adaptrack_s": a,
        "adaptrack_simulation_only_s": median(run_times),
        "numpy_s": b,
        "ratio": a / b,
        "rmse": rmse,
        "what": "adaptrack: load+prepare+execute+write CSV/summary (no plots); numpy: simulate+RMSE+CSV",
    }


# -- b. one step against its Pinocchio floor ------------------------------------------------------


def _workspace(sim):
    """The compiled workspace of ``sim``'s plan, or ``None`` (reference engine, 1-DOF closed form)."""
    plan = sim.plan
    if plan.engine == "native" and plan.name != "scalar":
        return workspace_for(sim.controller)
    return None


def _floor(model, data, samples, stages: int = 4, workspace=None, controller_stages: int | None = None) -> float:
    """Time per step of the step's Pinocchio calls alone, on states visited by the run.

    The arguments are split into row arrays before the clock starts and the stage loops are
    unrolled, so that the floor holds as little Python as a loop calling Pinocchio can.

    The regressor plan: per controller stage 2 computeJointTorqueRegressor, per plant stage 1
    aba. The payload-only plan (one adapted body, ``workspace.joint``; the cheaper
    exact kernels): per controller stage 2 rnea + 2 jointBodyRegressor + 1
    computeJointJacobian on the controller's own model.
    """
    q, v, a = samples
    controller_stages = stages if controller_stages is None else controller_stages
    rows = [
        (np.ascontiguousarray(q[k]), np.ascontiguousarray(v[k]), np.ascontiguousarray(a[k])) for k in range(q.shape[0])
    ]
    compiled = workspace
    joint = getattr(compiled, "joint", None)
    if joint is not None:
        one = "rnea(bm, bd, qk, vk, ak); jbr(bm, bd, j); rnea(bm, bd, qk, ak, ak); jbr(bm, bd, j); jac(bm, bd, qk, j)"
        names = {
            "rnea": pin.rnea,
            "jbr": pin.jointBodyRegressor,
            "jac": pin.computeJointJacobian,
            "bm": compiled.model,
            "bd": compiled.data,
            "j": joint,
        }
    else:
        one = "reg(model, data, qk, vk, ak); reg(model, data, qk, ak, ak)"
        names = {"reg": pin.computeJointTorqueRegressor}
    # The plan inlined 'controller_stages' times and aba 'stages' times: no inner loops.
    body = "; ".join([one] * controller_stages + ["aba(model, data, qk, vk, ak)"] * stages)
    scope = {"aba": pin.aba, "model": model, "data": data, **names}
    exec(f"def timed(rows):\n    for qk, vk, ak in rows:\n        {body}\n", scope)  # noqa: S102
    timed = scope["timed"]
    started = time.perf_counter()
    timed(rows)
    return (time.perf_counter() - started) / len(rows)


def _native_floor(model, samples, workspace, controller_stages: int, stages: int = 4) -> float:
    """The floor's calls made from compiled code through the native bridge: Pinocchio's C++ alone.

    The same calls on the same states as :func:`_floor`, from the bridge's C++ floor loop
    (``adaptrack_floor_loop``: no Python, no bindings): what the native loop cannot go below;
    its step minus this is its kernels and loop.
    """
    from adaptrack.engines import native

    bridge = native.bridge()
    q, v, a = (np.ascontiguousarray(x, dtype=float) for x in samples)
    data = model.createData()
    plant = bridge.models([(model, data)])
    compiled = workspace
    if compiled.joint is None:
        robot_data = model.createData()  # (held here: the bridge keeps only its address)
        robot, joint = bridge.models([(model, robot_data)]), -1
    else:
        robot, joint = bridge.models([(compiled.model, compiled.data)]), int(compiled.joint)
    args = (robot, plant, compiled.plan, joint, q, v, a, controller_stages, stages)
    bridge.floor(*args)  # warm
    times = []
    for _ in range(3):
        started = time.perf_counter()
        bridge.floor(*args)
        times.append((time.perf_counter() - started) / q.shape[0])
    return median(times)


def bench_steps(reps: int, duration: float, with_numpy: bool = False) -> dict:
    """Step cost against the floor; with ``with_numpy`` also the reference engine (the NumPy loop)."""
    out = {}
    for robot, (name, overrides) in STEP_CASES.items():
        prepared = _prepared(name, [f"simulation.duration={duration}", *overrides])
        sim = prepared.simulations[0]
        sim.lyapunov = False  # time the loop, not the post-processing
        sim.diagnostics = False  # (diagnostics are on by default: they are post-processing too)
        result = sim.run()
        model = prepared.robot.model
        data = model.createData()
        samples = (result.q, result.dq, np.ascontiguousarray(result.tau))
        sampled = getattr(sim, "mode", "continuous") == "sampled"
        # Controller evaluations per step: 4 RK4 stages, or in sampled mode one per control
        # period (Euler adaptation) or four (RK4 adaptation), per dt of the plant.
        kernel_stages = 4
        if sampled:
            per_period = 4 if getattr(sim, "adaptation_integrator", "euler") == "rk4" else 1
            kernel_stages = max(1, round(per_period / sim.control_steps))  # exact at 1 kHz, dt = 1 ms
        steps, floors, numpy_steps = [], [], []
        compiled = _workspace(sim)
        scalar = sim.plan.name == "scalar"
        native = sim.plan.engine == "native"
        for _ in range(reps):  # interleaved
            started = time.perf_counter()
            sim.run()
            steps.append((time.perf_counter() - started) / (sim.n_samples - 1))
            floors.append(_floor(model, data, samples, workspace=compiled, controller_stages=kernel_stages))
            if with_numpy:
                sim.engine = "reference"
                started = time.perf_counter()
                sim.run()
                numpy_steps.append((time.perf_counter() - started) / (sim.n_samples - 1))
                sim.engine = "auto"
        step, floor = median(steps), median(floors)
        # The ratio of each interleaved pair, then the median: a drift of the machine's speed
        # between repetitions (it is shared) cancels within a pair.
        ratio = median([a / b for a, b in zip(steps, floors)])
        path = "payload-only kernels" if getattr(compiled, "joint", None) is not None else "standard kernels"
        path = ("native engine, " if native else f"{sim.plan.engine} engine, ") + path
        if scalar:
            path = "1-DOF scalar path (no Pinocchio call per step; floor = standard kernels)"
        out[robot] = {
            "path": path,
            "nv": prepared.robot.nv,
            "step_us": step * 1e6,
            "floor_us": floor * 1e6,
            "ratio": ratio,
            "scenario": name,
            "parameterization": prepared.file.scenario.controller.parameterization.kind,
        }
        if native and compiled is not None:  # (the closed form has no Pinocchio call to floor)
            out[robot]["native_floor_us"] = _native_floor(model, samples, compiled, kernel_stages) * 1e6
        if with_numpy:
            out[robot]["numpy_step_us"] = median(numpy_steps) * 1e6
            out[robot]["numpy_ratio"] = median([a / b for a, b in zip(numpy_steps, floors)])
    return out


# -- c. controller update latency -----------------------------------------------------------------


def bench_update(calls: int, with_numpy: bool = False) -> dict:
    """Latency of SlotineLi.evaluate on Panda: the controller's own (NumPy) update, as a robot loop calls it."""
    prepared = _prepared("panda_payload.yaml", ["simulation.duration=1.0"])
    sim = prepared.simulations[0]
    controller = sim.controller
    result = sim.run()
    nv = prepared.robot.nv
    q_d, dq_d, ddq_d = sim.trajectory.sample(result.time)
    state = np.concatenate([result.theta_hat, np.zeros((result.time.size, controller.law.n_internal))], axis=1)
    rows = result.time.size
    clock = time.perf_counter_ns
    evaluate = controller.evaluate
    paths = (True,)
    timings = {path: np.empty(calls) for path in paths}
    block = 1000
    for first in range(0, calls, block):
        for path in paths:
            out = timings[path]
            for i in range(first, min(calls, first + block)):
                k = i % rows
                args = (result.q[k], result.dq[k], q_d[k], dq_d[k], ddq_d[k], state[k])
                started = clock()
                evaluate(*args)
                out[i] = clock() - started
    us = {path: t / 1e3 for path, t in timings.items()}
    out = {
        "robot": "panda",
        "nv": nv,
        "calls": calls,
        "median_us": float(np.median(us[True])),
        "p99_us": float(np.percentile(us[True], 99)),
        "parameterization": "payload_only",
    }
    out["what"] = "SlotineLi.evaluate: the controller's NumPy equations (engines accelerate loops, not controllers)"
    return out


# -- d. real-time factor --------------------------------------------------------------------------


def bench_rtf(reps: int, with_numpy: bool = False) -> dict:
    """Panda + payload, the whole Simulation.run: default path (NumPy path)."""
    paths = ["default"] + (["numpy"] if with_numpy else [])
    walls: dict[str, list[float]] = {path: [] for path in paths}
    for _ in range(reps):
        for path in paths:  # interleaved
            prepared = _prepared("panda_payload.yaml", [])
            sim = prepared.simulations[0]
            sim.engine = {"default": "auto", "numpy": "reference"}[path]
            started = time.perf_counter()
            sim.run()
            walls[path].append(time.perf_counter() - started)
    wall = median(walls["default"])
    what = "whole Simulation.run: loop, result, Lyapunov" + (", diagnostics" if sim.diagnostics else "")
    out = {"simulated_s": sim.duration, "dt": sim.dt, "wall_s": wall, "rtf": sim.duration / wall, "includes": what}
    for path in paths[1:]:
        out[f"{path}_wall_s"] = median(walls[path])
        out[f"{path}_rtf"] = sim.duration / median(walls[path])
    return out


# -- f. whole processes ---------------------------------------------------------------------------

PROCESS_TARGETS = {  # issue 16: what a user's run costs, not only the loop
    "first_step_max_s": 0.5,
    "panda_no_plots_over_loops_max": 2.5,
    "panda_plots_over_loops_max": 3.5,
    "lesson_over_seed_max": 0.5,
}


def _process_wall(argv: list[str], cwd: Path) -> float:
    """Wall time of one fresh process, from spawn to exit; it must succeed."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT / "src")}
    started = time.perf_counter()
    done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({done.returncode}): {done.stderr[-2000:]}")
    return wall


def _bare_loops(prepared) -> float:
    """Seconds of the run's simulations alone (every controller, diagnostics off), in this process."""
    total = 0.0
    for sim in prepared.simulations:
        sim.diagnostics = False
        started = time.perf_counter()
        sim.run()
        total += time.perf_counter() - started
    return total


#: What the seed's program does, asked of ``adaptrack run lesson``: the lesson's CSV
#: (``lesson_results.csv``, written by the scenario) and its two figures, joint position against
#: the desired one and the estimates; the extra outputs switched off (issue 16 allows it).
LESSON_SEED_JOB = ["--no-report", "--set", "outputs.plots=[tracking,estimates]", "--set", "outputs.diagnostics=false"]


def bench_process(reps: int, first_step: bool = True) -> dict:
    """Whole ``adaptrack`` processes against the loops they run, and the lesson against the seed's program.

    First the processes' time to their first simulated step (:func:`bench_first_step`; not with
    ``first_step=False``); then per repetition, in turn: ``run panda_payload --no-plots``, the
    same with plots, with every output (report.html too), with ``--threads 1``, the two bare loops
    of that run in this (warm) process, ``run lesson`` doing
    the seed's job (its CSV and its two figures, :data:`LESSON_SEED_JOB`), ``run lesson`` with
    every output of the scenario, and the seed's program (``lesson_numpy.py --plots``: simulate,
    CSV, its two PNGs). The report page is switched off in all but ``panda_all_outputs``.
    Medians over ``reps``.
    """
    import compileall

    # The package's bytecode, as `pip install` compiles it (this machine may set
    # PYTHONDONTWRITEBYTECODE): otherwise every process would compile the changed modules anew.
    compileall.compile_dir(str(ROOT / "src" / "adaptrack"), quiet=1)
    first = bench_first_step(reps) if first_step else {}
    adaptrack = [sys.executable, "-m", "adaptrack"]
    cases = {
        "panda_no_plots": adaptrack + ["run", "panda_payload", "--no-plots", "--no-report", "--quiet", "--out", "p"],
        "panda_plots": adaptrack + ["run", "panda_payload", "--plots", "--no-report", "--quiet", "--out", "pp"],
        # Every output, report.html and the seven PNGs included (the quick start's own command
        # writes no PNG since issue 24: benchmarks/quickstart_vs_peer.py measures it).
        "panda_all_outputs": adaptrack + ["run", "panda_payload", "--plots", "--quiet", "--out", "pa"],
        # The same without running the controllers side by side (the processes above use the
        # default threads: the usable cores, at most one per controller).
        "panda_no_plots_one_thread": adaptrack
        + ["run", "panda_payload", "--no-plots", "--no-report", "--quiet", "--threads", "1", "--out", "p1"],
        "lesson_seed_job": adaptrack + ["run", "lesson", *LESSON_SEED_JOB, "--quiet", "--out", "ls"],
        "lesson": adaptrack + ["run", "lesson", "--plots", "--no-report", "--quiet", "--out", "l"],
        "lesson_seed": [sys.executable, str(HERE / "lesson_numpy.py"), ".", "--plots"],
    }
    walls: dict[str, list[float]] = {name: [] for name in [*cases, "panda_bare_loops"]}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        for argv in cases.values():  # warm-up: file caches, the bridge
            _process_wall(argv, cwd)
        # The loops of the very run the processes do: the scenario's own controller and baseline.
        own_pair = lambda: prepare(load_scenario(SCENARIOS / "panda_payload.yaml", []))  # noqa: E731
        _bare_loops(own_pair())
        for _ in range(reps):
            for name, argv in cases.items():
                walls[name].append(_process_wall(argv, cwd))
            walls["panda_bare_loops"].append(_bare_loops(own_pair()))
        for path in sorted((cwd / "p").iterdir()):
            sizes[path.name] = path.stat().st_size
        variants = {"parquet": ["--set", "outputs.format=parquet"], "csv_every_10": ["--set", "outputs.every=10"]}
        for label, extra in variants.items():  # not timed: what the output options save on disk
            _process_wall(cases["panda_no_plots"][:-1] + [label] + extra, cwd)
            sizes.update({f"{label}/{p.name}": p.stat().st_size for p in sorted((cwd / label).iterdir())})
    m = {name: median(values) for name, values in walls.items()}
    return {
        **first,
        "median_s": m,
        "all_s": walls,
        "panda_no_plots_over_loops": m["panda_no_plots"] / m["panda_bare_loops"],
        "panda_plots_over_loops": m["panda_plots"] / m["panda_bare_loops"],
        "panda_no_plots_one_thread_over_loops": m["panda_no_plots_one_thread"] / m["panda_bare_loops"],
        "threads": _default_threads(),
        "lesson_over_seed": m["lesson_seed_job"] / m["lesson_seed"],
        "lesson_all_outputs_over_seed": m["lesson"] / m["lesson_seed"],
        "plot_workers": _plot_workers(),
        "panda_output_bytes": sizes,
        "targets": PROCESS_TARGETS,
        "what": {
            "panda_all_outputs": "run panda_payload: every output (CSVs, seven figures, report.html), "
            "the quick start's command",
            "panda_no_plots_one_thread": "run panda_payload --no-plots --threads 1: the controllers one after another, "
            "each accuracy estimate after them",
            "panda_bare_loops": "Simulation.run of the scenario's two controllers (slotine_li + its fixed_model "
            "baseline), diagnostics off, warm process",
            "lesson_seed": "the seed's Python program: simulate, CSV, two PNGs at 180 dpi "
            "(benchmarks/lesson_numpy.py --plots)",
            "lesson_seed_job": "adaptrack run lesson " + " ".join(LESSON_SEED_JOB) + ": lesson_results.csv (the seed's "
            "layout), tracking.png and estimates.png (and trajectory.csv, summary.json)",
            "lesson": "adaptrack run lesson --no-report: every output of the scenario (seven figures, diagnostics)",
            "report": "report.html switched off (--no-report) in every adaptrack process but panda_all_outputs",
        },
    }


FIRST_STEP_CASES = {  # a 1-step run of each: Panda (body plan) and the lesson (1-DOF closed form)
    "panda": [
        "run",
        "panda_payload",
        "--set",
        "simulation.duration=0.001",
        "--set",
        "compare=[]",
        "--no-plots",
        "--no-report",
        "--quiet",
        "--out",
        "first",
    ],
    "lesson": [
        "run",
        "lesson",
        "--set",
        "simulation.duration=0.001",
        "--no-plots",
        "--no-report",
        "--quiet",
        "--out",
        "first_lesson",
    ],
}


def _first_step(argv: list[str], cwd: Path, native_mode: str) -> tuple[float, float]:
    """One fresh process: (its time to the first simulated step, its whole wall time) [s].

    The first is exact: ``time.time()`` just before the process is started against the
    timestamp the process writes once its first engine run (here: its one step) is done
    (``ADAPTRACK_FIRST_STEP_FILE``, :func:`adaptrack.engines.registry.mark_first_loop`).
    """
    mark = cwd / "first_step.mark"
    mark.unlink(missing_ok=True)
    env = {
        **os.environ,
        "MPLBACKEND": "Agg",
        "PYTHONPATH": str(ROOT / "src"),
        "ADAPTRACK_NATIVE": native_mode,
        "ADAPTRACK_FIRST_STEP_FILE": str(mark),
    }
    started_epoch, started = time.time(), time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "adaptrack", *argv], cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed ({done.returncode}): {done.stderr[-2000:]}")
    return float(mark.read_text().split()[0]) - started_epoch, wall


def bench_first_step(reps: int) -> dict:
    """A process's time to its first simulated step (issue 16: <= 0.5 s), native and reference engines.

    ``adaptrack run`` of one 1 ms step, Panda and the lesson, in fresh processes, each on the
    native engine (the bridge built) and with ``ADAPTRACK_NATIVE=off`` (the reference engine:
    what a machine without a C++ compiler runs), alternated within each repetition; medians over
    ``reps``. Before timing, the package's bytecode is compiled (as ``pip install`` does; this
    machine's environment may set PYTHONDONTWRITEBYTECODE) and every case runs once (file caches).
    """
    import compileall

    compileall.compile_dir(str(ROOT / "src" / "adaptrack"), quiet=1)
    modes = {"native": "auto", "reference": "off"}
    first: dict[str, list[float]] = {f"{e}_{c}": [] for e in modes for c in FIRST_STEP_CASES}
    whole: dict[str, list[float]] = {name: [] for name in first}
    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        for mode in modes.values():  # warm-up
            for argv in FIRST_STEP_CASES.values():
                _first_step(argv, cwd, mode)
        for _ in range(reps):
            for engine, mode in modes.items():
                for case, argv in FIRST_STEP_CASES.items():
                    to_step, wall = _first_step(argv, cwd, mode)
                    first[f"{engine}_{case}"].append(to_step)
                    whole[f"{engine}_{case}"].append(wall)
    m = {name: median(values) for name, values in first.items()}
    return {
        "first_step_s": m["native_panda"],
        "first_step_lesson_s": m["native_lesson"],
        "first_step_reference_s": m["reference_panda"],
        "first_step_reference_lesson_s": m["reference_lesson"],
        "first_step_median_s": m,
        "first_step_all_s": first,
        "first_step_process_median_s": {name: median(values) for name, values in whole.items()},
        "first_step_what": (
            "process start (time.time() before it is spawned) to the end of its first simulated step "
            "(ADAPTRACK_FIRST_STEP_FILE), a 1-step `adaptrack run`; native engine (bridge built) and "
            "reference engine (ADAPTRACK_NATIVE=off); whole-process walls of the same runs beside"
        ),
    }


def _default_threads() -> int:
    """Threads ``adaptrack run panda_payload`` runs its two simulations on here (adaptrack.sim.jobs)."""
    from adaptrack.sim.jobs import default_threads

    return default_threads(2)


def _plot_workers() -> int:
    """How many processes ``adaptrack run`` draws its figures with on this machine."""
    from adaptrack.outputs.workers import PlotWorkers, usable_cores

    cores = usable_cores()
    return min(cores, PlotWorkers.MAX_WORKERS) if cores > 1 else 0


# -- g. every bundled scenario's controller ------------------------------------------------------

RTF_TARGETS = {"two_link_planar": 10.0, "panda": 5.0}  # issue 16: every law and plant option


def _timed_rtf(prepared, reps: int) -> dict:
    """Median wall of the bare ``Simulation.run`` (diagnostics off) after a warm-up run, and what ran."""
    sim = prepared.simulations[0]
    sim.diagnostics = False
    walls = []
    for rep in range(reps + 1):  # the first run loads the kernels: not counted
        started = time.perf_counter()
        sim.run()
        if rep:
            walls.append(time.perf_counter() - started)
    wall = median(walls)
    return {
        "loop_engine": sim.last_plan.engine,
        "plan": sim.last_plan.name,
        "mode": sim.mode,
        "simulated_s": sim.duration,
        "wall_s": wall,
        "walls_s": walls,
        "rtf": sim.duration / wall,
    }


#: Each law and plant option of issue 16's target on the two arms, as overrides of one base scenario
#: (5 s simulated): label -> overrides. The base is the plain gradient law, continuous, ideal plant.
OPTION_VARIANTS = {
    "gradient": [],
    "composite": [
        "controller.adaptation.law=composite",
        "controller.adaptation.composite.filter_bandwidth=10.0",
        "controller.adaptation.composite.weight=10.0",
    ],
    "physically_consistent": ["controller.adaptation.law=physically_consistent", "controller.adaptation.gamma=1.0"],
    "robust sigma + deadzone": ["controller.adaptation.robust.sigma=0.3", "controller.adaptation.robust.deadzone=0.01"],
    "realistic plant (noise, saturation), continuous": [
        "plant.sensor_noise.q=1e-4",
        "plant.sensor_noise.dq=1e-3",
        "plant.torque_noise=0.05",
        "plant.saturation=true",
    ],
    "sampled 1 kHz (realistic plant)": [
        "simulation.mode=sampled",
        "simulation.control_rate=1000",
        "plant.sensor_noise.q=1e-4",
        "plant.sensor_noise.dq=1e-3",
        "plant.torque_noise=0.05",
        "plant.saturation=true",
    ],
    "sampled 1 kHz, composite": [
        "simulation.mode=sampled",
        "simulation.control_rate=1000",
        "controller.adaptation.law=composite",
        "controller.adaptation.composite.filter_bandwidth=10.0",
        "controller.adaptation.composite.weight=10.0",
    ],
}
OPTION_BASES = {"two_link_planar": "two_link.yaml", "panda": "panda_payload.yaml"}


def bench_options(reps: int) -> dict:
    """Real-time factor of each law and plant option on the two-link arm and on Panda (``OPTION_VARIANTS``)."""
    out = {}
    for robot, base in OPTION_BASES.items():
        for label, overrides in OPTION_VARIANTS.items():
            prepared = prepare(load_scenario(SCENARIOS / base, ["compare=[]", "simulation.duration=5.0", *overrides]))
            x = _timed_rtf(prepared, reps)
            x.update(robot=robot, option=label, base=base, overrides=overrides, target_rtf=RTF_TARGETS[robot])
            out[f"{robot}: {label}"] = x
    return out


def bench_scenarios(reps: int) -> dict:
    """Real-time factor of each bundled scenario's controller under test (its law, plant options and
    mode): the bare ``Simulation.run`` of its whole duration (diagnostics off) on the engine
    ``engine="auto"`` takes (recorded with its plan), median of ``reps`` after a warm-up run."""
    out = {}
    for path in sorted(SCENARIOS.glob("*.yaml")):
        file = load_scenario(path, ["compare=[]"])
        prepared = prepare(file)
        robot = prepared.robot.name
        sc = file.scenario
        out[path.stem] = {  # loop_engine, plan: what engine="auto" ran
            "robot": robot,
            "controller": sc.controller.type,
            "law": sc.controller.adaptation.law if sc.controller.type == "slotine_li" else None,
            **_timed_rtf(prepared, reps),
            "mode": sc.simulation.mode,
            "engine": getattr(sc.plant, "engine", "pinocchio"),
            "target_rtf": RTF_TARGETS.get(robot),
        }
    return out


# -- e. sweep scaling -----------------------------------------------------------------------------


def bench_sweep(reps: int, runs: int = 16, duration: float = 20.0) -> dict | None:
    """16 Panda runs on a running local cluster of 1, then 2 workers (alternated); start-up apart.

    Each cluster is started (and warmed up: imports, compiled kernels, URDF caches) before the
    clock starts, as a user's cluster is; the time to start one is reported on its own line.
    """
    try:
        from distributed import Client

        from adaptrack.sweeps.schema import Sweep
        from adaptrack.sweeps.sweep import local_cluster, run_sweep
    except ImportError as exc:
        return {"skipped": f"dask[distributed] not installed ({exc})"}
    masses = [float(m) for m in np.round(np.linspace(0.5, 4.0, runs), 4)]
    sweep = Sweep.model_validate(
        {
            "base": str(SCENARIOS / "panda_payload.yaml"),
            "set": {"simulation.duration": duration, "compare": []},
            "grid": {"payloads.0.mass": masses},
        }
    )
    warm = Sweep.model_validate(
        {
            "base": str(SCENARIOS / "panda_payload.yaml"),
            "set": {"simulation.duration": 0.05, "compare": []},
            "grid": {"payloads.0.mass": [1.0, 2.0, 3.0, 4.0]},
        }
    )
    times: dict[int, list[float]] = {1: [], 2: []}
    startup: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(reps):
            for workers in (1, 2) if rep % 2 == 0 else (2, 1):  # alternate the order
                # A fresh cluster per measurement, alone on the machine; its start-up and a
                # warm-up sweep (imports, compiled kernels, URDF caches) happen before the clock.
                started = time.perf_counter()
                cluster = local_cluster(workers)
                try:
                    with Client(cluster) as client:
                        client.wait_for_workers(workers)
                    startup[workers].append(time.perf_counter() - started)
                    run_sweep(
                        warm,
                        Path(tmp) / "warm",
                        base_dir=SCENARIOS,
                        scheduler=cluster.scheduler_address,
                        progress=False,
                        plots=False,
                    )
                    started = time.perf_counter()
                    table = run_sweep(
                        sweep,
                        Path(tmp) / f"w{workers}",
                        base_dir=SCENARIOS,
                        scheduler=cluster.scheduler_address,
                        progress=False,
                        plots=False,
                    )
                    times[workers].append(time.perf_counter() - started)
                finally:
                    cluster.close()
                assert all(row["status"] == "ok" for row in table), table
    one, two = median(times[1]), median(times[2])
    return {
        "runs": runs,
        "duration_s": duration,
        "one_worker_s": one,
        "two_workers_s": two,
        "speedup": one / two,
        "all_s": times,
        "cluster_startup_s": {w: median(v) for w, v in startup.items()},
        "includes": "scheduling, 16 runs (prepare + simulate + summary), results.csv; not cluster start-up",
        "cores": os.cpu_count(),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument("--only", default="abcdefg", help="subset of the sections, e.g. 'bc'")
    parser.add_argument(
        "--update", action="store_true", help="keep the other sections of --out, replace only those run"
    )
    parser.add_argument("--out", type=Path, default=HERE / "results.json")
    parser.add_argument(
        "--with-numpy", action="store_true", help="also time the reference engine (the NumPy loop) in b and d"
    )
    parser.add_argument(
        "--markdown",
        type=Path,
        metavar="RESULTS_JSON",
        help="print the README's table rows from a results file, run nothing",
    )
    parser.add_argument(
        "--compare",
        type=Path,
        metavar="OLD",
        help="with --markdown: the targets of results file OLD beside those of the --markdown file",
    )
    parser.add_argument("--no-native", action="store_true", help="ADAPTRACK_NATIVE=off: reference engine")
    parser.add_argument(
        "--first-step-only",
        action="store_true",
        help="section f: only the time to the first step (with --update: into the stored section f)",
    )
    parser.add_argument(
        "--no-first-step",
        action="store_true",
        help="section f without the time to the first step (with --update: kept as stored)",
    )
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # stiffness warnings of the bundled scenarios' gains are known
    if args.markdown:
        new = json.loads(args.markdown.read_text())
        print(compare_markdown(json.loads(args.compare.read_text()), new) if args.compare else markdown(new))
        return 0
    reps = 3 if args.quick else 7
    import adaptrack
    from adaptrack.engines import native

    if args.no_native:
        os.environ["ADAPTRACK_NATIVE"] = "off"
        bridge = None
    else:
        bridge = native.bridge(wait=True)  # built now if needed (once), not timed

    results: dict = {
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "cores": os.cpu_count(),
            "pinocchio": pin.__version__,
            "numpy": np.__version__,
            "load_avg": os.getloadavg(),
        },
        "adaptrack": str(Path(adaptrack.__file__).parent),
        "targets": TARGETS,
        "native": str(bridge.path) if bridge is not None else None,
    }
    if "a" in args.only:
        results["lesson"] = bench_lesson(reps)
    if "b" in args.only:
        results["step"] = bench_steps(reps, duration=1.0 if args.quick else 2.0, with_numpy=args.with_numpy)
    if "c" in args.only:
        results["update"] = bench_update(5000 if args.quick else 20000, with_numpy=args.with_numpy)
    if "d" in args.only:
        results["rtf"] = bench_rtf(1 if args.quick else 3, with_numpy=args.with_numpy)
    if "f" in args.only and args.first_step_only:
        results["process"] = bench_first_step(3 if args.quick else 5)
        if args.update and args.out.is_file():  # the rest of section f as it was measured
            results["process"] = {**json.loads(args.out.read_text()).get("process", {}), **results["process"]}
    elif "f" in args.only:
        results["process"] = bench_process(3 if args.quick else 5, first_step=not args.no_first_step)
        if args.no_first_step and args.update and args.out.is_file():  # the first step as it was measured
            stored = json.loads(args.out.read_text()).get("process", {})
            results["process"] = {
                **{k: v for k, v in stored.items() if k.startswith("first_step")},
                **results["process"],
            }
    if "g" in args.only:
        results["scenarios"] = bench_scenarios(2 if args.quick else 5)
        results["options"] = bench_options(2 if args.quick else 5)
    if "e" in args.only and not args.skip_sweep:
        results["sweep"] = bench_sweep(2 if args.quick else 4)  # even: both orders equally often
    results["machine"]["load_avg_end"] = os.getloadavg()
    if args.update and args.out.is_file():  # a later section joins an earlier full run; its own load noted
        earlier = json.loads(args.out.read_text())
        for key in [k for k in results if k not in ("machine", "adaptrack", "targets", "native")]:
            earlier[key] = results[key]
            # (--first-step-only: the rest of section f keeps the machine it was measured on)
            noted = "process_first_step" if key == "process" and args.first_step_only else key
            if key == "process" and args.no_first_step and "process" in earlier.get("machine_of", {}):
                earlier["machine_of"].setdefault("process_first_step", earlier["machine_of"]["process"])
            earlier.setdefault("machine_of", {})[noted] = results["machine"]
        results = earlier
    args.out.write_text(json.dumps(results, indent=2) + "\n")  # before the report: a crash there loses nothing
    report(results)
    print(f"\nwrote {args.out}")
    return 0


def compare_markdown(old: dict, new: dict) -> str:
    """The speed targets of an earlier results file beside this one's (the figures each became).

    ``old``: a results file of the two-compiled-engine era (its ``loop_*`` entries are the
    ``numba`` engine's, the quick start's default then); ``new``: one of today's.
    """
    lines = [
        "| figure | before (2026-12-21: native built / numba, the quick start's default then) "
        "| now (native, the default) | target |",
        "|---|---|---|---|",
    ]
    for robot, b in new.get("step", {}).items():
        a = old.get("step", {}).get(robot)
        if a is None:
            continue
        before = f"{a['ratio']:.2f}×" + (f" / {a['loop_ratio']:.2f}×" if "loop_ratio" in a else "")
        lines.append(f"| step / floor, {robot} | {before} | {b['ratio']:.2f}× | ≤ 1.5× |")
    if "rtf" in old and "rtf" in new:
        a, b = old["rtf"], new["rtf"]
        before = f"{a['rtf']:.1f}×" + (f" / {a['loop_rtf']:.1f}×" if "loop_rtf" in a else "")
        lines.append(f"| Panda + payload, 20 s at 1 kHz, real-time factor | {before} | {b['rtf']:.1f}× | ≥ 10× |")
    if "process" in old and "process" in new:
        a, b = old["process"], new["process"]
        before = f"{a['first_step_s']:.2f} s ({a['first_step_lesson_s']:.2f} s)"
        if "first_step_numba_s" in a:
            before += f" / {a['first_step_numba_s']:.2f} s ({a['first_step_numba_lesson_s']:.2f} s)"
        lines.append(
            f"| first simulated step, Panda (lesson) | {before} | "
            f"{b['first_step_s']:.2f} s ({b['first_step_lesson_s']:.2f} s) | ≤ 0.5 s |"
        )
    for name, b in new.get("options", {}).items():
        a = old.get("options", {}).get(name)
        if a is not None:
            target = "≥ 10×" if name.startswith("two_link") else "≥ 5×"
            lines.append(
                f"| {name}, real-time factor | {a['rtf']:.1f}× ({a['loop_engine']}) | "
                f"{b['rtf']:.1f}× ({b['loop_engine']}) | {target} |"
            )
    return "\n".join(lines)


def markdown(r: dict) -> str:
    """The table rows (default path, reference engine's first step, NumPy path, target) from a results dict."""
    t, lines = r["targets"], []

    def line(what, default, loop, numpy, target):
        lines.append(f"| {what} | {default} | {loop} | {numpy} | {target} |")

    if "lesson" in r:
        x = r["lesson"]
        line(
            "lesson end to end / plain NumPy lesson",
            f"{x['adaptrack_s']:.2f} s / {x['numpy_s']:.2f} s = {x['ratio']:.2f}×",
            "",
            "",
            f"≤ {t['lesson_ratio_max']:g}×",
        )
    for robot, x in r.get("step", {}).items():
        loop = f"C++ calls {x['native_floor_us']:.1f} µs" if "native_floor_us" in x else ""
        numpy = f"{x['numpy_step_us']:.0f} µs, {x['numpy_ratio']:.1f}×" if "numpy_step_us" in x else ""
        line(
            f"step / floor, {robot}",
            f"{x['step_us']:.1f} µs / {x['floor_us']:.1f} µs: {x['ratio']:.2f}×",
            loop,
            numpy,
            f"≤ {t['step_over_floor_max']:g}×",
        )
    if "update" in r:
        x = r["update"]
        numpy = f"{x['numpy_median_us']:.1f} µs (p99 {x['numpy_p99_us']:.0f})" if "numpy_median_us" in x else ""
        line(
            "controller update, Panda, median",
            f"{x['median_us']:.1f} µs (p99 {x['p99_us']:.0f})",
            "",
            numpy,
            f"≤ {t['update_median_us_max']:g} µs",
        )
    if "rtf" in r:
        x = r["rtf"]
        loop = ""
        numpy = f"{x['numpy_rtf']:.1f}×" if "numpy_rtf" in x else ""
        line(
            "Panda + payload, 20 s at 1 kHz, real-time factor",
            f"{x['rtf']:.1f}×",
            loop,
            numpy,
            f"≥ {t['panda_rtf_min']:g}×",
        )
    if "process" in r:
        x, pt, m = r["process"], r["process"]["targets"], r["process"]["median_s"]
        reference = (
            f"{x['first_step_reference_s']:.2f} s ({x['first_step_reference_lesson_s']:.2f} s)"
            if "first_step_reference_s" in x
            else ""
        )
        what = (
            "process start to its first simulated step"
            if "first_step_what" in x  # exact (ADAPTRACK_FIRST_STEP_FILE)
            else "whole process to its first simulated step"
        )  # (an upper bound: results before the timestamp)
        line(
            f"{what}, Panda (lesson)",
            f"{x['first_step_s']:.2f} s ({x['first_step_lesson_s']:.2f} s)",
            reference,
            "",
            f"≤ {pt['first_step_max_s']:g} s",
        )
        line(
            "`run panda_payload --no-plots` / its two bare loops",
            f"{m['panda_no_plots']:.2f} s / {m['panda_bare_loops']:.2f} s = {x['panda_no_plots_over_loops']:.1f}×",
            "",
            "",
            f"≤ {pt['panda_no_plots_over_loops_max']:g}×",
        )
        line(
            "`run panda_payload` (plots) / its two bare loops",
            f"{m['panda_plots']:.2f} s / {m['panda_bare_loops']:.2f} s = {x['panda_plots_over_loops']:.1f}×",
            "",
            "",
            f"≤ {pt['panda_plots_over_loops_max']:g}×",
        )
        if "panda_all_outputs" in m:
            line(
                "`run panda_payload` with every output (report.html too: the quick start) / its two bare loops",
                f"{m['panda_all_outputs']:.2f} s / {m['panda_bare_loops']:.2f} s = "
                f"{m['panda_all_outputs'] / m['panda_bare_loops']:.1f}×",
                "",
                "",
                "",
            )
        if "panda_no_plots_one_thread" in m:
            line(
                "`run panda_payload --no-plots --threads 1` (one after another) / its two bare loops",
                f"{m['panda_no_plots_one_thread']:.2f} s / {m['panda_bare_loops']:.2f} s = "
                f"{x['panda_no_plots_one_thread_over_loops']:.1f}×",
                "",
                "",
                "",
            )
        size = x["panda_output_bytes"]
        per_run = {
            label: sum(v for k, v in size.items() if k.startswith(prefix) and "trajectory" in k)
            for label, prefix in (("CSV", "trajectory"), ("Parquet", "parquet/"), ("CSV, every 10", "csv_every_10/"))
        }
        line(
            "Panda 20 s run, trajectory files (both controllers)",
            ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in per_run.items()),
            "",
            "",
            "",
        )
        if "lesson_seed_job" in m:
            line(
                "`run lesson` doing the seed's job (its CSV, its two figures) / the seed's Python program",
                f"{m['lesson_seed_job']:.2f} s / {m['lesson_seed']:.2f} s = {x['lesson_over_seed']:.2f}×",
                "",
                "",
                f"≤ {pt['lesson_over_seed_max']:g}×",
            )
            line(
                "`run lesson` with every output (seven figures, diagnostics) / the seed's Python program",
                f"{m['lesson']:.2f} s / {m['lesson_seed']:.2f} s = {x['lesson_all_outputs_over_seed']:.2f}×",
                "",
                "",
                "",
            )
        else:
            line(
                "`run lesson` (plots) / the seed's Python program (CSV + plots)",
                f"{m['lesson']:.2f} s / {m['lesson_seed']:.2f} s = {x['lesson_over_seed']:.2f}×",
                "",
                "",
                f"≤ {pt['lesson_over_seed_max']:g}×",
            )
    for name, x in r.get("scenarios", {}).items():
        target = f"≥ {x['target_rtf']:g}×" if x.get("target_rtf") else ""
        law = f"{x['law']}, " if x.get("law") else ""
        ran = f" on {x['loop_engine']}" if x.get("loop_engine") else ""
        line(f"{name} ({x['robot']}, {law}{x['mode']}), real-time factor{ran}", f"{x['rtf']:.1f}×", "", "", target)
    for x in r.get("options", {}).values():
        line(
            f"{x['option']}, {x['robot']} ({x['base']}, 5 s), real-time factor on {x['loop_engine']}",
            f"{x['rtf']:.1f}×",
            "",
            "",
            f"≥ {x['target_rtf']:g}×",
        )
    if "sweep" in r and "skipped" not in r["sweep"]:
        x = r["sweep"]
        line(
            "16-run sweep, 1 / 2 workers",
            f"{x['one_worker_s']:.1f} s / {x['two_workers_s']:.1f} s = {x['speedup']:.2f}×",
            "",
            "",
            f"≥ {t['sweep_speedup_min']:g}×",
        )
    return "\n".join(lines)


def report(r: dict) -> None:
    t = r["targets"]
    rows = []

    def row(what, value, target, ok):
        rows.append((what, value, target, "ok" if ok else "MISSED"))

    if "lesson" in r:
        x = r["lesson"]
        row(
            "a. lesson end to end / plain NumPy",
            f"{x['adaptrack_s']:.3f} s / {x['numpy_s']:.3f} s = {x['ratio']:.2f}x",
            f"<= {t['lesson_ratio_max']}x",
            x["ratio"] <= t["lesson_ratio_max"],
        )

    def numpy(x, text):  # the NumPy reference path, when measured (--with-numpy)
        return f"  [NumPy path: {text.format(**x)}]" if any(k.startswith("numpy") for k in x) else ""

    for robot, x in r.get("step", {}).items():
        row(
            f"b. step {robot} ({x['nv']} DOF)",
            f"{x['step_us']:.1f} us, floor {x['floor_us']:.1f} us: {x['ratio']:.2f}x"
            + numpy(x, "{numpy_step_us:.1f} us: {numpy_ratio:.2f}x"),
            f"<= {t['step_over_floor_max']}x",
            x["ratio"] <= t["step_over_floor_max"],
        )
    for robot, x in r.get("step", {}).items():
        if "native_floor_us" in x:
            rows.append(
                (
                    f"   native step, {robot}",
                    f"Pinocchio C++ calls {x['native_floor_us']:.1f} us + kernels and "
                    f"loop {x['step_us'] - x['native_floor_us']:.1f} us",
                    "",
                    "",
                )
            )
    if "update" in r:
        x = r["update"]
        row(
            "c. SlotineLi.evaluate, Panda",
            f"median {x['median_us']:.1f} us, p99 {x['p99_us']:.1f} us"
            + numpy(x, "median {numpy_median_us:.1f} us, p99 {numpy_p99_us:.1f} us"),
            f"<= {t['update_median_us_max']} us",
            x["median_us"] <= t["update_median_us_max"],
        )
    if "rtf" in r:
        x = r["rtf"]
        row(
            "d. Panda + payload, 20 s at 1 kHz",
            f"{x['wall_s']:.2f} s wall, RTF {x['rtf']:.1f}x" + numpy(x, "{numpy_wall_s:.2f} s, RTF {numpy_rtf:.1f}x"),
            f">= {t['panda_rtf_min']}x",
            x["rtf"] >= t["panda_rtf_min"],
        )
    if "sweep" in r:
        x = r["sweep"]
        if "skipped" in x:
            rows.append(("e. sweep 16 runs, 1 vs 2 workers", "skipped: " + x["skipped"], "", ""))
        else:
            row(
                "e. sweep 16 runs, 1 vs 2 workers",
                f"{x['one_worker_s']:.1f} s / {x['two_workers_s']:.1f} s = {x['speedup']:.2f}x",
                f">= {t['sweep_speedup_min']}x",
                x["speedup"] >= t["sweep_speedup_min"],
            )
            up = {int(k): v for k, v in x["cluster_startup_s"].items()}  # JSON made the keys strings
            rows.append(
                ("   cluster start-up (not timed above)", f"1 worker {up[1]:.1f} s, 2 workers {up[2]:.1f} s", "", "")
            )
    if "process" in r:
        x, pt, m = r["process"], r["process"]["targets"], r["process"]["median_s"]
        if "first_step_s" in x:  # (absent from a --no-first-step run without --update)
            row(
                "f. process to first simulated step, Panda",
                f"{x['first_step_s']:.2f} s (lesson {x['first_step_lesson_s']:.2f} s)",
                f"<= {pt['first_step_max_s']} s",
                x["first_step_s"] <= pt["first_step_max_s"],
            )
        row(
            "f. run panda_payload --no-plots / bare loops",
            f"{m['panda_no_plots']:.2f} s / {m['panda_bare_loops']:.2f} s = {x['panda_no_plots_over_loops']:.2f}x",
            f"<= {pt['panda_no_plots_over_loops_max']}x",
            x["panda_no_plots_over_loops"] <= pt["panda_no_plots_over_loops_max"],
        )
        row(
            "f. run panda_payload (plots) / bare loops",
            f"{m['panda_plots']:.2f} s / {m['panda_bare_loops']:.2f} s = {x['panda_plots_over_loops']:.2f}x",
            f"<= {pt['panda_plots_over_loops_max']}x",
            x["panda_plots_over_loops"] <= pt["panda_plots_over_loops_max"],
        )
        if "panda_all_outputs" in m:
            rows.append(("   the same with every output (report.html)", f"{m['panda_all_outputs']:.2f} s", "", ""))
        if "panda_no_plots_one_thread" in m:
            rows.append(
                (
                    "   the same --no-plots, --threads 1",
                    f"{m['panda_no_plots_one_thread']:.2f} s = {x['panda_no_plots_one_thread_over_loops']:.2f}x",
                    "",
                    "",
                )
            )
        lesson = m.get("lesson_seed_job", m["lesson"])
        row(
            "f. run lesson (the seed's job) / seed's Python program",
            f"{lesson:.2f} s / {m['lesson_seed']:.2f} s = {x['lesson_over_seed']:.2f}x",
            f"<= {pt['lesson_over_seed_max']}x",
            x["lesson_over_seed"] <= pt["lesson_over_seed_max"],
        )
        sizes = ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in x["panda_output_bytes"].items())
        rows.append(("   panda_payload output (20 s, 1 kHz)", sizes, "", ""))
    for name, x in r.get("scenarios", {}).items():
        target = x.get("target_rtf")
        row(
            f"g. {name} ({x['robot']}, {x.get('law')}, {x['mode']}; {x.get('loop_engine', '?')})",
            f"RTF {x['rtf']:.1f}x ({x['simulated_s']:g} s in {x['wall_s']:.2f} s)",
            f">= {target}x" if target else "",
            target is None or x["rtf"] >= target,
        )
    for name, x in r.get("options", {}).items():
        row(
            f"g. option {name} ({x['loop_engine']})",
            f"RTF {x['rtf']:.1f}x ({x['simulated_s']:g} s in {x['wall_s']:.2f} s)",
            f">= {x['target_rtf']}x",
            x["rtf"] >= x["target_rtf"],
        )
    widths = [max(len(str(c[i])) for c in rows) for i in range(4)]
    print(f"adaptrack benchmarks ({r['adaptrack']}); load average {r['machine']['load_avg']}")
    for c in rows:
        print("  ".join(str(v).ljust(w) for v, w in zip(c, widths)))


if __name__ == "__main__":
    sys.exit(main())
