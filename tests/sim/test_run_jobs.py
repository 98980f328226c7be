"""A run's simulations and accuracy estimates side by side (adaptrack.sim.jobs).

* the number of threads changes no bit of any result or output file;
* ``execute(settle=False)`` leaves the estimates to :func:`summary`, which waits for them;
* cancelling stops a running simulation at its next progress report, and ``close`` leaves no
  thread behind; a job's error reaches the caller; with one thread, jobs run in order, when asked;
* a signal while two controllers simulate ends the process at once (128 + signal), nothing left.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from functools import partial
from pathlib import Path

import numpy as np
import pytest

from adaptrack.outputs.run_outputs import summary, write_outputs
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import _simulate, prepare
from adaptrack.sim.jobs import Cancelled, RunJobs, default_threads

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"

CASES = {  # two or three controllers each, on the native and the reference engines
    "panda_payload": ["simulation.duration=2.0"],
    "two_link": ["simulation.duration=3.0"],
    "ur5_realistic": ["simulation.duration=2.0"],  # seeded sensor and torque noise, saturation, sampled
    "lesson_sampled": [
        "simulation.duration=3.0",
        "compare=[fixed_model, computed_torque]",
        "simulation.mode=sampled",
        "simulation.control_rate=500",
    ],
}


def _prepared(case: str, tmp: Path | None = None):
    name = "lesson" if case == "lesson_sampled" else case
    return prepare(load_scenario(SCENARIOS / f"{name}.yaml", CASES[case]), tmp)


def _arrays(result) -> dict[str, np.ndarray]:
    header, rows = result.table()
    arrays = {"table": np.asarray(rows), "tau": np.asarray(result.tau)}
    if result.diagnostics is not None:
        arrays["diagnostics"] = result.diagnostics.columns()[1]
    return arrays


def _threads_alive() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("adaptrack-run")]


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_number_of_threads_changes_no_bit(case, tmp_path):
    seen = {1: set(), 3: set()}
    one = _prepared(case, tmp_path / "one").execute(lambda *a: seen[1].add(threading.current_thread().name), threads=1)
    many = _prepared(case, tmp_path / "many").execute(
        lambda *a: seen[3].add(threading.current_thread().name), threads=3
    )
    assert seen[1] == {"MainThread"}
    assert len(seen[3]) >= 2 and all(n.startswith("adaptrack-run") for n in seen[3]), seen[3]  # really side by side
    assert list(one.results) == list(many.results) and len(one.results) >= 2
    for name in one.results:
        a, b = _arrays(one.results[name]), _arrays(many.results[name])
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(a[key], b[key], equal_nan=True), (name, key)
        assert one.results[name].integration == many.results[name].integration, name
        assert "absent" in one.results[name].integration or one.results[name].integration["q_error"] >= 0
    write_outputs(one, plots=False)
    write_outputs(many, plots=False)
    files = sorted(p.name for p in (tmp_path / "one").iterdir())
    assert files == sorted(p.name for p in (tmp_path / "many").iterdir())
    for name in files:
        if name != "summary.json":
            assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "many" / name).read_bytes(), name
    s1, s2 = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("one", "many"))
    assert s1["controllers"] == s2["controllers"]
    assert s1["parameters"] == s2["parameters"]
    assert _threads_alive() == []


def test_settle_false_leaves_the_estimates_to_the_summary():
    prepared = _prepared("two_link")
    outcome = prepared.execute(settle=False, threads=2)
    content = summary(outcome)  # waits for them
    for name, entry in content["controllers"].items():
        assert entry["integration"] == outcome.results[name].integration
        assert "q_error" in entry["integration"], entry["integration"]
    assert _threads_alive() == []


def test_default_threads_are_the_cores_at_most_one_per_simulation():
    from adaptrack.sim.jobs import usable_cores

    assert default_threads(1) == 1
    assert 1 <= default_threads(8) <= 8
    assert default_threads(8) == min(8, usable_cores())
    assert default_threads(0) == 1


def test_cancelling_stops_a_running_simulation_at_its_next_report():
    long = prepare(load_scenario(SCENARIOS / "two_link.yaml", ["simulation.duration=400", "compare=[]"]))
    jobs = RunJobs(2)
    future = jobs.submit(partial(_simulate, long.simulations[0], None))
    time.sleep(0.5)  # the loop is running (400 s of simulation: several seconds at least)
    assert not future.done()
    started = time.monotonic()
    jobs.close(cancel=True)
    stopped = time.monotonic() - started
    with pytest.raises(Cancelled):
        future.result()
    assert stopped < 2.0, stopped  # one chunk of the loop (~50 reports per run), not the whole run
    assert _threads_alive() == []


def test_a_jobs_error_reaches_the_caller_and_the_others_still_run():
    def fails(check):
        raise ValueError("boom")

    for threads in (1, 2):
        jobs = RunJobs(threads)
        bad, good = jobs.submit(fails), jobs.submit(lambda check: 42)
        with pytest.raises(ValueError, match="boom"):
            bad.result()
        assert good.result() == 42
        jobs.close()
    assert _threads_alive() == []


def test_one_thread_runs_the_jobs_in_order_when_asked():
    ran = []
    jobs = RunJobs(1)
    first = jobs.submit(lambda check: ran.append("first") or 1)
    second = jobs.submit(lambda check: ran.append("second") or 2)
    assert ran == []  # nothing runs at submission
    assert second.result() == 2 and ran == ["first", "second"]
    assert first.result() == 1 and ran == ["first", "second"]  # each job once
    cancelled = jobs.submit(lambda check: ran.append("never"))
    jobs.close(cancel=True)
    assert ran == ["first", "second"] and not cancelled.done


def test_a_diverging_controller_beside_a_running_one(tmp_path):
    prepared = prepare(
        load_scenario(
            SCENARIOS / "lesson.yaml",
            ["simulation.duration=4", "compare=[fixed_model]", "controller.adaptation.gamma=1e9"],
        )
    )
    outcome = prepared.execute(threads=2)
    assert list(outcome.diverged) == ["slotine_li"]
    assert outcome.results["fixed_model"].completed
    assert outcome.results["slotine_li"].integration == {"absent": "the run did not complete (diverged)"}
    assert _threads_alive() == []


def test_a_signal_while_two_controllers_simulate_ends_the_run_at_once(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "adaptrack",
            "run",
            "two_link",
            "--no-plots",
            "--quiet",
            "--threads",
            "2",
            "--set",
            "simulation.duration=400",
            "--out",
            str(out),
        ],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not any(".out.staging-" in p.name for p in tmp_path.iterdir()):  # the simulations are starting
        assert proc.poll() is None and time.monotonic() < deadline, (
            proc.stderr.read() if proc.poll() is not None else ""
        )
        time.sleep(0.01)
    time.sleep(1.0)
    started = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    ended = time.monotonic() - started
    assert proc.returncode == 128 + signal.SIGINT, stderr
    assert "interrupted (SIGINT)" in stderr and "Traceback" not in stderr, stderr
    assert ended < 5.0, ended  # the two loops (400 s each) are stopped, not waited for
    assert [p.name for p in tmp_path.iterdir()] == [], "no output folder, no staging folder"


def test_loops_that_hold_the_gil_run_one_at_a_time():
    """two_link's baselines run on the reference engine (Python per step): never side by side."""
    prepared = _prepared("two_link")
    engines = {sim.controller.name: sim.plan.engine for sim in prepared.simulations}
    held = [name for name, engine in engines.items() if engine == "reference"]
    assert len(held) >= 2, engines
    spans: dict[str, list[float]] = {}

    def progress(name, done, total):
        spans.setdefault(name, []).append(time.perf_counter())

    prepared.execute(progress, threads=3)
    a, b = (spans[name] for name in held[:2])
    assert max(a) < min(b) or max(b) < min(a), "two GIL-holding loops overlapped"
