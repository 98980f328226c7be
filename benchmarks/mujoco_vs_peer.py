"""The MuJoCo plant path against the peer script's MuJoCo loop, on the same job, alternated in one run.

Each repetition runs, one after the other (so that load drifts hit every side):

- ``peer``: ``python benchmarks/peer_panda_payload.py`` (MuJoCo's RK4 at 1 ms, Slotine–Li in
  Python on Pinocchio, the adaptive controller and the fixed model, 20 s each; the logs saved),
  whole process; its own loop time (it prints "X s for both loops");
- ``adaptrack``: ``adaptrack run scenarios/panda_payload.yaml --set plant.engine=mujoco --set
  plant.integrator=rk4 --set plant.timestep=0.001 --no-plots`` (the same job: both controllers,
  the tables and summary written), whole process;
- ``loops``: one process that prepares that run and times, for both controllers, the engine's
  loop alone (``engine.run``: the in-process loop time, the figure the peer's compares with)
  and ``Simulation.run`` (the loop plus the result's diagnostics), with the native bridge (the
  MuJoCo loop in C++) and with ``ADAPTRACK_NATIVE=off`` (the Python step API).

Whole processes are timed from outside (wall, and CPU of the process and its children); the
tables give medians over the repetitions and the ratio to the peer. Results go to
benchmarks/mujoco_vs_peer.json; ``--markdown`` prints the tables of a results file.

    python benchmarks/mujoco_vs_peer.py [--reps 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "panda_payload.yaml"
RESULTS = ROOT / "benchmarks" / "mujoco_vs_peer.json"
OVERRIDES = ["plant.engine=mujoco", "plant.integrator=rk4", "plant.timestep=0.001"]
COMMAND = (
    "adaptrack run scenarios/panda_payload.yaml --set plant.engine=mujoco --set plant.integrator=rk4 "
    "--set plant.timestep=0.001 --no-plots"
)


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


def loops() -> dict:
    """In this process: prepare the run, then per controller its engine's loop alone and ``Simulation.run``, timed.

    ``loop``: ``engine.run`` of the simulation's problem (the closed loop, what the peer's loop
    time covers); ``run``: ``Simulation.run`` (the loop again, plus the result and its
    diagnostics: excitation, identifiability, the peer computes none of these). Seconds.
    """
    from adaptrack.engines.registry import choose
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    prepared = prepare(load_scenario(SCENARIO, OVERRIDES))
    out: dict = {"plans": {}, "rmse": {}, "loop": 0.0, "run": 0.0}
    for sim in prepared.simulations:
        name = sim.controller.name
        problem = sim.problem()
        engine, plan = choose(problem, sim.engine)
        start = time.perf_counter()
        engine.run(problem, plan)
        out["loop"] += time.perf_counter() - start
        start = time.perf_counter()
        result = sim.run()
        out["run"] += time.perf_counter() - start
        out["plans"][name] = f"{sim.last_plan.engine}/{sim.last_plan.name}"
        out["rmse"][name] = float(result.metrics().rmse)
    return out


def run(reps: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg"}
    env.pop("ADAPTRACK_NATIVE", None)
    off = {**env, "ADAPTRACK_NATIVE": "off"}
    python = sys.executable
    peer = [python, str(ROOT / "benchmarks" / "peer_panda_payload.py")]
    ours = [python, "-m", "adaptrack", "run", str(SCENARIO), "--quiet", "--no-plots"]
    for item in OVERRIDES:
        ours += ["--set", item]
    rows: dict[str, list[float]] = {k: [] for k in ("peer", "adaptrack", "peer_cpu", "adaptrack_cpu")}
    labels = ("adaptrack (native)", "adaptrack (ADAPTRACK_NATIVE=off)")
    loop_rows: dict[str, list[float]] = {"peer": []}
    for label in labels:
        loop_rows[f"{label}: engine loop"] = []
        loop_rows[f"{label}: Simulation.run"] = []
    plans: dict = {}
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="adaptrack-mujoco-vs-peer-") as tmp:
        work = Path(tmp)
        _timed([*ours, "--out", str(work / "warm")], env, work)  # the bridge built and cached, bytecode
        for rep in range(reps):
            done = _timed([*peer, "--out", str(work / f"peer_{rep}")], env, work)
            rows["peer"].append(done["wall_s"])
            rows["peer_cpu"].append(done["cpu_s"])
            loop_rows["peer"].append(float(re.search(r"\(([\d.]+) s for both loops\)", done["stdout"]).group(1)))
            done = _timed([*ours, "--out", str(work / f"ours_{rep}")], env, work)
            rows["adaptrack"].append(done["wall_s"])
            rows["adaptrack_cpu"].append(done["cpu_s"])
            for label, environment in zip(labels, (env, off)):
                done = _timed([python, __file__, "--loops"], environment, work)
                timed = json.loads(done["stdout"].strip().splitlines()[-1])
                loop_rows[f"{label}: engine loop"].append(timed["loop"])
                loop_rows[f"{label}: Simulation.run"].append(timed["run"])
                plans[label] = {"plans": timed["plans"], "rmse": timed["rmse"]}
            print(
                f"rep {rep + 1}: peer {rows['peer'][-1]:.2f} s, adaptrack {rows['adaptrack'][-1]:.2f} s; loops: "
                + ", ".join(f"{name} {values[-1]:.2f} s" for name, values in loop_rows.items()),
                flush=True,
            )
    median = lambda values: round(statistics.median(values), 3)  # noqa: E731
    processes = {
        name: {"wall_s": median(rows[name]), "cpu_s": median(rows[f"{name}_cpu"])} for name in ("peer", "adaptrack")
    }
    for row in processes.values():
        row["vs_peer"] = round(row["wall_s"] / processes["peer"]["wall_s"], 2)
    in_process = {name: {"both_s": median(values)} for name, values in loop_rows.items()}
    for row in in_process.values():
        row["vs_peer"] = round(row["both_s"] / in_process["peer"]["both_s"], 2)
    return {
        "reps": reps,
        "command": COMMAND,
        "processes": processes,
        "loops": in_process,
        "plans": plans,
        "samples": {"processes": rows, "loops": loop_rows},
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_start": [round(x, 2) for x in load],
            "load_average_end": [round(x, 2) for x in os.getloadavg()],
        },
    }


def markdown(report: dict) -> str:
    machine = report["machine"]
    lines = [
        f"Medians of {report['reps']} alternated repetitions (load average {machine['load_average_start'][0]} "
        f"at the start, {machine['load_average_end'][0]} at the end, {machine['cpus']} cores):",
        "",
        "| both controllers' loops, in process | s | / peer's |",
        "|---|---|---|",
    ]
    for name, row in report["loops"].items():
        lines.append(f"| {name} | {row['both_s']:.2f} | {row['vs_peer']:.2f}× |")
    lines += ["", "| whole process | wall [s] | CPU [s] | wall / peer's |", "|---|---|---|---|"]
    for name, row in report["processes"].items():
        label = "peer script" if name == "peer" else f"`{report['command']}`"
        lines.append(f"| {label} | {row['wall_s']:.2f} | {row['cpu_s']:.2f} | {row['vs_peer']:.2f}× |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--loops", action="store_true", help="(internal) time both loops in this process")
    parser.add_argument("--markdown", action="store_true", help="print the tables of --out")
    args = parser.parse_args(argv)
    if args.loops:
        print(json.dumps(loops()))
        return 0
    if args.markdown:
        print(markdown(json.loads(args.out.read_text())))
        return 0
    report = run(args.reps)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
