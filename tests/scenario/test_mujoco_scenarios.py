"""Every bundled scenario runs on the MuJoCo plant (``--set plant.engine=mujoco``), same outputs.

The runs are real ``adaptrack run`` processes, two at a time. Scenarios whose metrics are not
asserted run shortened (long enough to cover their payload events). Claims checked:

* every scenario completes on MuJoCo and writes the files a Pinocchio run writes, with the same
  CSV columns; ``summary.json`` records the engine and its settings, and the step API's timing;
* ``panda_payload``, ``ur5_payload``, ``panda_payload_swap`` (full runs, with
  ``compare=[computed_torque, fixed_model]``): in every payload phase's last 2 s, the adaptive
  controller's RMSE is at least 5x lower than computed torque's (inverse dynamics + PD) on the
  nominal, payload-free model, and than the fixed-model (frozen Slotine–Li) baseline's;
* the lesson on MuJoCo (implicitfast, 1 ms, 1 kHz control): its RMSE is reported beside the
  Pinocchio plant's and lies within 1 % of the lesson's published 0.034508 rad.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from ruamel.yaml import YAML

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((REPO / "scenarios").glob("*.yaml"))
NAMES = [p.stem for p in SCENARIOS]
FULL = {"ur5_payload", "panda_payload", "panda_payload_swap", "lesson"}
PAYLOAD_CLAIMS = ["panda_payload", "ur5_payload", "panda_payload_swap"]


def _data(path: Path) -> dict:
    return YAML(typ="safe").load(path.read_text())


def _duration(path: Path) -> float | None:
    if path.stem in FULL:
        return None
    data = _data(path)
    events = [0.0]
    for payload in data.get("payloads") or []:
        events += [float(payload.get(k) or 0.0) for k in ("attach", "detach")]
    return min(float(data["simulation"]["duration"]), max(0.5, max(events) + 0.5))


def _run(path: Path, out: Path, engine: str = "mujoco") -> subprocess.CompletedProcess:
    args = [
        sys.executable,
        "-m",
        "adaptrack.cli.main",
        "run",
        str(path),
        "--out",
        str(out),
        "--no-plots",
        "--quiet",
        "--set",
        f"plant.engine={engine}",
    ]
    duration = _duration(path)
    if duration is not None:
        args += ["--set", f"simulation.duration={duration}"]
    if path.stem in PAYLOAD_CLAIMS:  # both baselines on the nominal model, whatever the file compares
        args += ["--set", "compare=[computed_torque, fixed_model]"]
    return subprocess.run(args, capture_output=True, text=True, timeout=1200)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("mujoco")
    order = sorted(SCENARIOS, key=lambda p: (p.stem not in FULL, -float(_data(p)["simulation"]["duration"])))
    jobs = [(p, root / p.stem, "mujoco") for p in order] + [
        (REPO / "scenarios/lesson.yaml", root / "lesson_pin", "pinocchio")
    ]
    with ThreadPoolExecutor(max_workers=2) as pool:
        futures = {out.name: pool.submit(_run, p, out, engine) for p, out, engine in jobs}
        return {name: (future.result(), root / name) for name, future in futures.items()}


@pytest.mark.parametrize("path", SCENARIOS, ids=NAMES)
def test_bundled_scenario_runs_on_mujoco(path: Path, runs):
    proc, out = runs[path.stem]
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    engine = summary["engine"]
    assert engine["plant"] == "mujoco" and engine["integrator"] == "implicitfast"
    assert engine["timestep"] == float(_data(path)["simulation"].get("dt", 1e-3))
    assert engine["control"] == "sampled" and engine["control_rate"] > 0
    assert summary["plant"]["engine"] == "mujoco"
    for name, entry in summary["controllers"].items():
        assert entry["completed"] is True, name
        assert math.isfinite(entry["rmse"]) and entry["rmse"] < 1.0, (name, entry["rmse"])
        timing = summary["volatile"]["step_time_by_controller"][name]  # measured: a volatile field
        assert timing["calls"] > 0 and 0 < timing["mean_us"] <= timing["worst_us"], timing
        assert (out / entry["csv"]).exists()


def test_a_mujoco_run_writes_what_a_pinocchio_run_writes(runs):
    (_, mujoco_out), (_, pin_out) = runs["lesson"], runs["lesson_pin"]
    assert sorted(p.name for p in mujoco_out.iterdir()) == sorted(p.name for p in pin_out.iterdir())
    for csv in pin_out.glob("*.csv"):
        pinocchio = csv.read_text().splitlines()[0].split(",")
        mujoco = (mujoco_out / csv.name).read_text().splitlines()[0].split(",")
        # Every column of the continuous run, plus the commanded torque of any sampled run (the
        # motors' ctrlrange may clip the applied one).
        assert [c for c in mujoco if c in pinocchio] == pinocchio
        extra = ["tau_cmd_joint"] if csv.name == "trajectory.csv" else []
        assert [c for c in mujoco if c not in pinocchio] == extra, csv.name


@pytest.mark.parametrize("name", PAYLOAD_CLAIMS)
def test_adaptive_beats_computed_torque_on_mujoco_in_every_payload_phase(name, runs):
    summary = json.loads((runs[name][1] / "summary.json").read_text())
    adaptive = summary["controllers"]["slotine_li"]
    for baseline in ("computed_torque", "fixed_model"):
        assert summary["controllers"][baseline]["model"] == "nominal"
        ratios = _ratios(summary, adaptive, summary["controllers"][baseline])
        print(f"\n{name} on MuJoCo: {baseline} / adaptive RMSE, last 2 s of each payload phase: {ratios}")
        assert ratios and min(ratios) >= 5.0, (baseline, ratios)


def _ratios(summary, adaptive, baseline) -> list[float]:
    ratios = []
    for mine, theirs in zip(adaptive["phases"], baseline["phases"], strict=True):
        if not summary["payloads"] or not any(
            p["t_on"] <= mine["t_start"] and (p["t_off"] is None or mine["t_start"] < p["t_off"])
            for p in summary["payloads"]
        ):
            continue  # no payload attached: nothing unknown to adapt to
        assert math.isfinite(mine["rmse_last2"]) and mine["rmse_last2"] > 0
        ratios.append(theirs["rmse_last2"] / mine["rmse_last2"])
    return ratios


def test_the_lesson_on_mujoco_beside_the_pinocchio_plant(runs):
    mujoco = json.loads((runs["lesson"][1] / "summary.json").read_text())["controllers"]["slotine_li"]["rmse"]
    pinocchio = json.loads((runs["lesson_pin"][1] / "summary.json").read_text())["controllers"]["slotine_li"]["rmse"]
    print(f"\nlesson RMSE: Pinocchio plant {pinocchio:.6f} rad, MuJoCo implicitfast 1 ms {mujoco:.6f} rad")
    assert abs(pinocchio - 0.034508) < 5e-7  # the published figure (continuous RK4)
    assert abs(mujoco - pinocchio) <= 0.01 * pinocchio
    assert mujoco != pinocchio  # a different engine, sampled control: not the same numbers
