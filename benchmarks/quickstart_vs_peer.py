"""The quick start's command against the peer script, alternated in one run, and where its time goes.

Each repetition runs, one after the other in this order (so that load drifts hit every side):

- ``peer``: ``python benchmarks/peer_panda_payload.py`` (the same Panda payload job as a user's
  script: MuJoCo's RK4 plant, Slotine–Li in Python on Pinocchio, one evaluation per step, both
  controllers, the logs saved) — and ``peer --plot`` (plus one matplotlib figure);
- ``quickstart``: ``adaptrack run scenarios/panda_payload.yaml`` with every default output;
- ``quickstart --no-plots``: the same without report.html (tables, summary, diagnostics), and
  ``quickstart --plots``: with the seven PNG figures too (every output there is);
- ``first step``: each side's process from its start to the end of its first simulated step
  (``ADAPTRACK_FIRST_STEP_FILE``: adaptrack's runs and the peer script write ``time.time()``
  there after their first step), a one-step run of each (the peer ``--duration 0.001``,
  adaptrack ``--set simulation.duration=0.001``, its baseline left out);
- ``loops``: the peer's two loops as it prints them, against the quick start's two closed loops
  alone (``engine.run`` of each simulation's problem, in the split's process; ``Simulation.run``
  adds the result, V and the diagnostics: the split's loop rows);
- ``split``: one process that does the quick start's work part by part, one after another on
  one thread, timing each part: imports, ``prepare``, the controller's loop, the baseline's
  loop, each integration-accuracy estimate, the tables (``write_outputs`` without figures),
  and ``report.html``; and, for ``--plots``, the matplotlib import and each PNG figure (the
  quick start's command writes no PNG: the last row of the whole processes has them).

Whole processes are timed from outside (wall, and CPU of the process and its children); the
table gives medians over the repetitions and the ratio to the peer. Results go to
benchmarks/quickstart_vs_peer.json; ``--markdown`` prints the table of a results file.

    python benchmarks/quickstart_vs_peer.py [--reps 5] [--native auto|off]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "panda_payload.yaml"
RESULTS = ROOT / "benchmarks" / "quickstart_vs_peer.json"


def _timed(command: list[str], env: dict, cwd: Path) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=cwd, timeout=1800)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "stdout": done.stdout}


def split(out: Path) -> dict:
    """The quick start's work part by part in this process, on one thread: seconds per part."""
    parts: dict[str, float] = {}
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        parts[name] = round(now - clock, 4)
        clock = now

    from adaptrack.outputs.run_outputs import write_outputs
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import RunOutcome, prepare

    lap("imports")
    prepared = prepare(load_scenario(SCENARIO), out / "run")
    lap("prepare")
    from adaptrack.engines import choose

    engine_loops = 0.0  # the closed loops alone (engine.run: what the peer's printed loop time holds)
    for sim in prepared.simulations:
        problem = sim.problem()
        engine, plan = choose(problem, sim.engine)
        started = time.perf_counter()
        engine.run(problem, plan)
        engine_loops += time.perf_counter() - started
    clock = time.perf_counter()  # (not a part of the quick start's work: measured beside it)
    results = {}
    for index, sim in enumerate(prepared.simulations):
        results[sim.controller.name] = sim.run()
        lap("loop (controller under test)" if index == 0 else f"loop (baseline {sim.controller.name})")
    parts["engine"] = prepared.simulations[0].last_plan.engine
    parts["engine_loops"] = round(engine_loops, 4)
    for index, sim in enumerate(prepared.simulations):
        results[sim.controller.name].integration = prepared._accuracy(index, results[sim.controller.name])
        lap(f"accuracy estimate ({sim.controller.name})")
    outcome = RunOutcome(prepared, results, {}, 0.0)
    write_outputs(outcome, plots=False, report=False)
    lap("tables, diagnostics, summary")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401

    from adaptrack.outputs.figures.registry import figure_names
    from adaptrack.outputs.plots import render_plots

    lap("matplotlib import (--plots)")
    for stem in figure_names():  # each PNG figure, as `--plots` writes them (the quick start writes none)
        for name, png in render_plots(outcome, [stem]).items():
            (out / name).write_bytes(png)
        lap(f"figure {stem} (--plots)")
    outcome.report(out / "report.html")
    lap("report.html")
    return parts


def _first_step(command: list[str], env: dict, cwd: Path) -> float:
    """Seconds from spawning ``command`` to the end of its first simulated step (its mark file)."""
    mark = cwd / "first_step.mark"
    mark.unlink(missing_ok=True)
    started = time.time()
    _timed(command, {**env, "ADAPTRACK_FIRST_STEP_FILE": str(mark)}, cwd)
    return float(mark.read_text().split()[0]) - started


def run(reps: int, native: str) -> dict:
    import compileall

    # The package's bytecode first, as `pip install` compiles it (this machine's environment may
    # set PYTHONDONTWRITEBYTECODE, and every process would compile adaptrack's sources again).
    compileall.compile_dir(str(ROOT / "src" / "adaptrack"), quiet=1)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg", "ADAPTRACK_NATIVE": native}
    python = sys.executable
    commands = {
        "peer": [python, str(ROOT / "benchmarks" / "peer_panda_payload.py")],
        "peer --plot": [python, str(ROOT / "benchmarks" / "peer_panda_payload.py"), "--plot"],
        "quickstart": [python, "-m", "adaptrack", "run", str(SCENARIO), "--quiet"],
        "quickstart --no-plots": [python, "-m", "adaptrack", "run", str(SCENARIO), "--quiet", "--no-plots"],
        "quickstart --plots": [python, "-m", "adaptrack", "run", str(SCENARIO), "--quiet", "--plots"],
    }
    times: dict[str, list[dict]] = {name: [] for name in commands}
    first_step_commands = {
        "peer": [*commands["peer"], "--duration", "0.001"],
        "quickstart": [
            *commands["quickstart --no-plots"],
            "--no-report",
            "--set",
            "simulation.duration=0.001",
            "--set",
            "compare=[]",
        ],
    }
    first_steps: dict[str, list[float]] = {name: [] for name in first_step_commands}
    peer_loops: list[float] = []
    splits = []
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="adaptrack-vs-peer-") as tmp:
        work = Path(tmp)
        warm = _timed([*commands["quickstart"], "--out", str(work / "warm")], env, work)  # kernels cached, bytecode
        del warm
        for rep in range(reps):
            for name, command in commands.items():
                target = work / f"{name.replace(' ', '_')}_{rep}"
                times[name].append(_timed([*command, "--out", str(target)], env, work))
                if name == "peer":  # "(X s for both loops)"
                    peer_loops.append(float(times[name][-1]["stdout"].split(" s for both loops")[0].rsplit("(", 1)[1]))
            for name, command in first_step_commands.items():
                first_steps[name].append(_first_step([*command, "--out", str(work / f"first_{name}_{rep}")], env, work))
            done = _timed([python, __file__, "--split", str(work / f"split_{rep}")], env, work)
            splits.append(json.loads(done["stdout"].strip().splitlines()[-1]))
            print(f"rep {rep + 1}: " + ", ".join(f"{n} {t[-1]['wall_s']:.2f} s" for n, t in times.items()), flush=True)
    medians = {
        name: {
            "wall_s": round(statistics.median(t["wall_s"] for t in runs), 3),
            "cpu_s": round(statistics.median(t["cpu_s"] for t in runs), 3),
        }
        for name, runs in times.items()
    }
    peer = medians["peer"]["wall_s"]
    for row in medians.values():
        row["vs_peer"] = round(row["wall_s"] / peer, 2)
    keys = [k for k in splits[0] if k not in ("engine", "engine_loops")]
    parts = {k: round(statistics.median(s[k] for s in splits), 3) for k in keys}
    ours = [s["engine_loops"] for s in splits]
    first = {name: round(statistics.median(values), 3) for name, values in first_steps.items()}
    return {
        "reps": reps,
        "native": native,
        "engine": splits[0]["engine"],
        "processes": medians,
        "first_step_s": {**first, "quickstart / peer": round(first["quickstart"] / first["peer"], 2)},
        "loops_s": {
            "peer (MuJoCo RK4 + Python Slotine-Li, both controllers)": round(statistics.median(peer_loops), 3),
            "quickstart (both controllers, engine.run)": round(statistics.median(ours), 3),
            "peer / quickstart": round(statistics.median(peer_loops) / statistics.median(ours), 2),
        },
        "parts": parts,
        "machine": {
            "cores": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_start": [round(x, 2) for x in load],
            "load_average_end": [round(x, 2) for x in os.getloadavg()],
        },
    }


def markdown(report: dict) -> str:
    """The tables of benchmarks/README.md from a results dict."""
    lines = [
        f"Whole processes, medians of {report['reps']} alternated repetitions (engine `{report['engine']}`, "
        f"load average {report['machine']['load_average_start'][0]} at the start, "
        f"{report['machine']['load_average_end'][0]} at the end):",
        "",
        "| process | wall [s] | CPU [s] | wall / peer's |",
        "|---|---|---|---|",
    ]
    for name, row in report["processes"].items():
        lines.append(f"| `{name}` | {row['wall_s']:.2f} | {row['cpu_s']:.2f} | {row['vs_peer']:.2f}× |")
    if "first_step_s" in report:
        f, loops = report["first_step_s"], report["loops_s"]
        lines += [
            "",
            f"Time to the first simulated step (process start to the end of its first step, medians): "
            f"peer {f['peer']:.2f} s, quick start {f['quickstart']:.2f} s ({f['quickstart / peer']:.2f}× the peer's).",
            "The loops alone (medians): " + ", ".join(f"{k} {v:.2f}" for k, v in loops.items()) + " (× for the ratio).",
        ]
    total = sum(report["parts"].values())
    lines += [
        "",
        f"The quick start's work part by part, one after another on one thread (medians; {total:.2f} s in all):",
        "",
        "| part | s | share |",
        "|---|---|---|",
    ]
    for name, seconds in report["parts"].items():
        lines.append(f"| {name} | {seconds:.3f} | {100 * seconds / total:.0f} % |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument(
        "--native",
        choices=["auto", "off"],
        default="auto",
        help="auto: the native engine, what the quick start gives (default); off: the reference engine",
    )
    parser.add_argument("--split", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--markdown", action="store_true", help="print the tables of the results file, run nothing")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    if args.split is not None:
        args.split.mkdir(parents=True)
        print(json.dumps(split(args.split)))
        return 0
    if args.markdown:
        print(markdown(json.loads(args.out.read_text())))
        return 0
    report = run(args.reps, args.native)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
