"""Every bundled scenario validates and runs; the headline ones show what they claim.

``scenarios/*.yaml`` is globbed, so a new scenario is covered automatically. To keep the suite's
time sane, scenarios whose metrics are not asserted run shortened (``--set
simulation.duration=...``, long enough to cover their payload events); ``ur5_payload``,
``panda_payload`` and ``panda_payload_swap`` run in full, since their claims are about the end of
the run. The runs are real ``adaptrack run`` processes, two at a time.

Claims checked:

* ``ur5_payload``, ``panda_payload``: the adaptive controller's RMSE over the last 5 s is at
  least 5x lower than the fixed-model baseline's on the nominal (payload-free) model;
* ``panda_payload_swap``: ``summary.json`` reports the RMSE per payload phase for each
  controller, and tracking recovers after each event;
* ``two_link`` (ideal case): V is logged and never increases by more than 1e-8 V(0) per step.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML

from adaptrack.cli.main import main

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((REPO / "scenarios").glob("*.yaml"))
NAMES = [p.stem for p in SCENARIOS]

#: Run in full: their assertions are about the end of the run or every payload phase.
FULL = {"ur5_payload", "panda_payload", "panda_payload_swap"}
#: Shortened, but long enough for the property checked on them.
DURATION = {"two_link": 5.0}


def _data(path: Path) -> dict:
    return YAML(typ="safe").load(path.read_text())


def _short_duration(path: Path) -> float | None:
    """None: full run; else a duration that still covers every payload event (+0.5 s)."""
    if path.stem in FULL:
        return None
    data = _data(path)
    full = float(data["simulation"]["duration"])
    events = [0.0]
    for payload in data.get("payloads") or []:
        events += [float(payload.get(k) or 0.0) for k in ("attach", "detach")]
    wanted = DURATION.get(path.stem, max(0.5, max(events) + 0.5))
    return min(full, wanted)


def _run(path: Path, out: Path) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", "adaptrack.cli.main", "run", str(path), "--out", str(out), "--no-plots", "--quiet"]
    duration = _short_duration(path)
    if duration is not None:
        args += ["--set", f"simulation.duration={duration}"]
    return subprocess.run(args, capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, tuple[subprocess.CompletedProcess, Path]]:
    """All bundled scenarios, run once, two processes at a time (longest first)."""
    root = tmp_path_factory.mktemp("bundled")
    order = sorted(SCENARIOS, key=lambda p: (p.stem not in FULL, -float(_data(p)["simulation"]["duration"])))
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {p.stem: pool.submit(_run, p, root / p.stem) for p in order}
        return {name: (future.result(), root / name) for name, future in futures.items()}


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    data = np.array([[float(v) if v != "" else math.nan for v in row] for row in rows[1:]], dtype=float)
    return rows[0], data


def errors(header: list[str], data: np.ndarray) -> np.ndarray:
    """Position errors, shape (N, nv)."""
    return np.column_stack([data[:, i] for i, name in enumerate(header) if name.startswith("e_")])


# ----------------------------------------------------------------------------------------------
# every scenario
# ----------------------------------------------------------------------------------------------


def test_the_bundled_scenarios_are_found():
    assert {"lesson", "two_link", "ur5_payload", "panda_payload", "panda_payload_swap"} <= set(NAMES)


@pytest.mark.parametrize("path", SCENARIOS, ids=NAMES)
def test_bundled_scenario_validates(path: Path, capsys):
    code = main(["check", str(path)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.out.startswith(f"{path.resolve()}: ok ("), captured.out
    assert "error" not in captured.err


@pytest.mark.parametrize("path", SCENARIOS, ids=NAMES)
def test_bundled_scenario_runs(path: Path, runs):
    proc, out = runs[path.stem]
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    data = _data(path)
    baselines = [c if isinstance(c, str) else c.get("name", c["type"]) for c in data.get("compare") or []]
    expected = {data["controller"].get("type", "slotine_li"), *baselines}
    assert set(summary["controllers"]) == expected
    duration = _short_duration(path) or float(data["simulation"]["duration"])
    n = int(round(duration / float(data["simulation"].get("dt", 1e-3)))) + 1
    for name, entry in summary["controllers"].items():
        assert entry["completed"] is True, name
        assert math.isfinite(entry["rmse"]) and entry["rmse"] < 1.0, (name, entry["rmse"])
        header, rows = read_csv(out / entry["csv"])
        assert rows.shape == (n, len(header)), (name, rows.shape)
        assert np.isfinite(rows[:, :-1]).all(), name
    if data.get("outputs", {}).get("lesson_csv"):
        assert (out / "lesson_results.csv").exists()


# ----------------------------------------------------------------------------------------------
# the claims
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["ur5_payload", "panda_payload"])
def test_adaptive_beats_the_fixed_model_on_an_unknown_payload(name: str, runs):
    proc, out = runs[name]
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulation"]["duration"] == 20.0, "asserted on the full run"
    adaptive = summary["controllers"]["slotine_li"]["rmse_last5"]
    ct = summary["controllers"]["fixed_model"]["rmse_last5"]
    print(f"{name}: rmse_last5 adaptive {adaptive:.6f} rad, fixed model {ct:.6f} rad, ratio {ct / adaptive:.1f}")
    assert adaptive * 5 <= ct, f"adaptive {adaptive:.6g} rad vs fixed model {ct:.6g} rad"
    assert adaptive < 0.01, "the adaptive controller tracks to within 10 mrad at the end"


def test_swap_reports_and_recovers_per_phase(runs):
    """Per-phase RMSE is in summary.json, and tracking recovers after each payload event.

    "Recovers" is checked three ways for every phase of the adaptive run, using the position
    error e (all joints) from trajectory.csv:

    * the RMSE over the phase's last 2 s is at most a quarter of the phase's peak |e| (the
      transient after the event has died out, not merely stayed small);
    * after an event, it is lower than the RMSE over the first second after the event
      (the error decreases while the estimates adapt);
    * it is below 5 mrad (0.3 deg), which is more than 10x below what the fixed model on the
      nominal model keeps in the same window while it carries the payload.
    """
    proc, out = runs["panda_payload_swap"]
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["simulation"]["duration"] == 26.0
    bounds = [(0.0, 4.0), (4.0, 14.0), (14.0, 26.0)]
    for name, entry in summary["controllers"].items():
        phases = entry["phases"]
        assert [(round(p["t_start"], 9), round(p["t_end"], 9)) for p in phases] == bounds, name
        header, data = read_csv(out / entry["csv"])
        t, e = data[:, 0], errors(header, data)
        for p, (t0, t1) in zip(phases, bounds):
            last = t1 + 1e-9 if t1 == 26.0 else t1
            in_phase = (t >= t0) & (t < last)
            settled = in_phase & (t >= last - 2.0)
            assert p["rmse"] == pytest.approx(math.sqrt(np.mean(e[in_phase] ** 2)), rel=1e-9), (name, t0)
            assert p["rmse_last2"] == pytest.approx(math.sqrt(np.mean(e[settled] ** 2)), rel=1e-9), (name, t0)

    adaptive = summary["controllers"]["slotine_li"]
    ct = summary["controllers"]["fixed_model"]
    header, data = read_csv(out / "trajectory.csv")
    t, e = data[:, 0], errors(header, data)
    report = []
    for i, (p, (t0, t1)) in enumerate(zip(adaptive["phases"], bounds)):
        in_phase = (t >= t0) & (t <= t1)
        peak = float(np.max(np.abs(e[in_phase])))
        first = math.sqrt(np.mean(e[(t >= t0) & (t < t0 + 1.0)] ** 2))
        last2 = p["rmse_last2"]
        report.append(
            f"[{t0:g}, {t1:g}] s: rmse {p['rmse']:.6f}, first 1 s {first:.6f}, last 2 s {last2:.6f}, "
            f"peak |e| {peak:.6f}; fixed model last 2 s {ct['phases'][i]['rmse_last2']:.6f}"
        )
        assert last2 <= peak / 4, report[-1]
        assert last2 < 0.005, report[-1]
        if i > 0:  # after an event
            assert last2 < first, report[-1]
            assert last2 * 10 < ct["phases"][i]["rmse_last2"], report[-1]
    print("\n".join(report))


def test_two_link_lyapunov_function_never_increases(runs):
    proc, out = runs["two_link"]
    assert proc.returncode == 0, proc.stderr
    header, data = read_csv(out / "trajectory.csv")
    assert header[-1] == "V"
    V = data[:, -1]
    assert np.isfinite(V).all(), "V is logged at every sample in the ideal case"
    assert V[0] > 0
    steps = np.diff(V)
    worst = float(np.max(steps))
    print(f"two_link: V(0) = {V[0]:.6g}, V(end) = {V[-1]:.6g}, largest step increase {worst:.3g}")
    assert worst <= 1e-8 * V[0], f"V increased by {worst:.3g} in one step (V(0) = {V[0]:.6g})"
    assert V[-1] < V[0]
