"""Diagnostics that are right or absent (issue 11): each test fails on the 0.2 behaviour.

* V was left blank whenever the truth was not exactly in the parameterized set, even when the
  difference lies in directions the regressor never sees;
* the physical-consistency flag was computed on the least-norm lift of lumped estimates;
* after a divergence the terminal said "0.001 s simulated" and "diverged at t = 0.002 s", and a
  phase row ran backwards (1.000 - 0.050 s, RMSE nan);
* only the controller under test had per-phase metrics; no control effort, no recovery time;
* non-physical or unidentified final estimates were not mentioned on the terminal.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from adaptrack.outputs.run_outputs import summary
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def read_table(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and rows of a trajectory CSV (empty fields: NaN)."""
    with path.open() as handle:
        header = handle.readline().strip().split(",")
    data = np.genfromtxt(path, delimiter=",", skip_header=1, missing_values="", filling_values=np.nan)
    return header, data.reshape(-1, len(header))


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "adaptrack", *map(str, args)], capture_output=True, text=True, cwd=cwd)


@pytest.fixture(scope="module")
def book_on_half_model():
    # The adaptive controller of the textbook example believing a 50 % model: the held part (link
    # inertias about x, y, link 1's mass and first moment...) is wrong, but the horizontal arm's torque
    # never shows it, so the controller can still represent the plant and V is its Lyapunov function.
    return prepare(
        load_scenario(SCENARIOS / "slotine_li_two_link.yaml", ["controller.model={scaled: 0.5}", "compare=[]"])
    ).execute()


def test_V_is_computed_when_only_unseen_parameters_differ(book_on_half_model):
    result = book_on_half_model.main
    param = book_on_half_model.prepared.controllers[0].parameterization
    truth = book_on_half_model.prepared.simulations[0].plant.theta[0]
    assert not param.represents(truth)  # the 0.2 check: not exactly in the set, so V was blank
    assert result.V is not None and np.isfinite(result.V).all()
    # And it is a Lyapunov function: non-increasing (to integration error).
    assert np.max(np.diff(result.V)) <= 1e-7 * result.V[0]
    assert summary(book_on_half_model)["controllers"]["slotine_li"]["lyapunov"] == {"computed": True}


def test_V_absent_says_why(tmp_path):
    # Adapting only the forearm's mass cannot represent a payload with an offset centre of mass and
    # its own inertia: V absent, with the reason.
    outcome = prepare(
        load_scenario(
            SCENARIOS / "two_link.yaml",
            [
                "simulation.duration=0.2",
                "compare=[]",
                "controller.parameterization.kind=subset",
                "controller.parameterization.parameters=[forearm.m]",
                "payloads=[{frame: tool, mass: 1.0, com: [0.05, 0, 0], inertia: [0.01, 0.01, 0.01]}]",
            ],
        )
    ).execute()
    result = outcome.main
    assert result.V is None
    entry = summary(outcome)["controllers"]["slotine_li"]["lyapunov"]
    assert entry["computed"] is False
    assert "cannot represent the plant of payload phase 0" in entry["reason"] and "forearm.mc_x" in entry["reason"]
    record = summary(outcome)["controllers"]["slotine_li"]
    assert record["lyapunov"]["reason"] == result.V_note


def test_physical_flag_only_for_bodies_whose_ten_parameters_are_estimated(book_on_half_model):
    diag = book_on_half_model.main.diagnostics
    assert diag is not None
    assert diag.bodies == () and diag.pseudo_inertia_min_eig is None  # 0.2: link1, link2 with negative eigenvalues
    assert "no body has all ten" in diag.summary()["physical"]["absent"]


def test_physical_flag_kept_for_fully_estimated_bodies():
    outcome = prepare(load_scenario(SCENARIOS / "two_link.yaml", ["simulation.duration=0.3", "compare=[]"])).execute()
    diag = outcome.main.diagnostics
    assert diag.bodies == ("upper_arm", "forearm") and diag.pseudo_inertia_min_eig.shape[1] == 2


def test_divergence_time_is_one_instant_and_phase_rows_stop_there(tmp_path):
    text = (SCENARIOS / "lesson.yaml").read_text()
    path = tmp_path / "lesson.yaml"
    path.write_text(text)
    proc = _cli(
        "run",
        path,
        "--out",
        tmp_path / "out",
        "--no-plots",
        "--no-report",
        "--set",
        "controller.adaptation.gamma=1e9",
        "--set",
        "payloads=[{frame: link, mass: 1.0, inertia: [0.01, 0.01, 0.01], attach: 1.0}]",
    )
    assert proc.returncode == 3, proc.stderr
    error = next(line for line in proc.stderr.splitlines() if "diverged at t =" in line)
    when = error.split("diverged at t = ")[1].split(" s")[0]
    assert f"diverged at t = {when} s" in proc.stdout.splitlines()[0], proc.stdout  # 0.2: "0.001 s simulated"
    record = json.loads((tmp_path / "out" / "summary.json").read_text())["controllers"]["slotine_li"]
    assert record["diverged"]["time"] == pytest.approx(float(when))
    for row in record["phases"]:
        assert row["t_start"] <= row["t_end"], row  # 0.2: a row 1.000 - 0.050 s
    assert len(record["phases"]) == 1 and "1.000 -" not in proc.stdout


@pytest.fixture(scope="module")
def swap(tmp_path_factory):
    out = tmp_path_factory.mktemp("swap")
    proc = _cli(
        "run",
        SCENARIOS / "two_link.yaml",
        "--out",
        out,
        "--no-plots",
        "--no-report",
        "--set",
        "simulation.duration=4.0",
        "--set",
        "payloads=[{frame: tool, mass: 1.5, inertia: [0.002, 0.002, 0.002], attach: 1.5, detach: 3.0}]",
        "--set",
        "compare=[fixed_model, computed_torque, {type: computed_torque, name: ct_08, model: {scaled: 0.8}}]",
    )
    assert proc.returncode == 0, proc.stderr
    return proc, out, json.loads((out / "summary.json").read_text())


def test_every_controller_gets_phases_effort_and_recovery(swap):
    proc, out, record = swap
    for name, entry in record["controllers"].items():
        header, data = read_table(out / entry["file"])
        col = {h: i for i, h in enumerate(header)}
        t = data[:, col["time"]]
        tau = data[:, [col[h] for h in header if h.startswith("tau_")]]
        e = data[:, [col[h] for h in header if h.startswith("e_")]]
        assert [round(p["t_start"], 9) for p in entry["phases"]] == [0.0, 1.5, 3.0], name
        for p in entry["phases"]:
            mask = (t >= p["t_start"]) & (t < (p["t_end"] + 1e-9 if p["t_end"] == 4.0 else p["t_end"]))
            assert p["torque_rms"] == pytest.approx(math.sqrt(np.mean(tau[mask] ** 2)), rel=1e-9), name
        assert entry["effort"]["torque_rms"] == pytest.approx(math.sqrt(np.mean(tau**2)), rel=1e-9)
        # Recovery, recomputed from the CSV: the first instant after which |e| stays within the threshold common
        # to every controller (a fraction of the desired motion's amplitude) to the end of the phase.
        rule = record["metrics"]["recovery"]
        q_d = data[:, [col[h] for h in header if h.startswith("q_d_")]]
        amplitude = float(np.max((q_d.max(axis=0) - q_d.min(axis=0)) / 2))
        assert rule["amplitude"] == pytest.approx(amplitude, rel=1e-3)
        assert (
            rule["threshold"] == pytest.approx(rule["fraction"] * rule["amplitude"], rel=1e-12)
            and rule["fraction"] == 0.05
        )
        norm = np.linalg.norm(e, axis=1)
        for event, stop in zip(entry["recovery"], (3.0, 4.0 + 1e-9)):
            t0 = event["t_event"]
            assert event["threshold"] == rule["threshold"], name  # the same for every controller
            after = np.flatnonzero((t >= t0) & (t < stop))
            bad = after[norm[after] > rule["threshold"]]
            if event["recovered"]:
                expected = 0.0 if bad.size == 0 else t[bad[-1] + 1] - t0
                assert event["recovery_time"] == pytest.approx(expected, abs=1e-9), (name, t0)
            else:
                assert bad.size and bad[-1] == after[-1]
        assert entry["type"] in ("slotine_li", "fixed_model", "computed_torque")
    # The ranking a reader makes: the 0.3 threshold was each controller's own error before the event
    # times 2, so a controller that tracked badly throughout "recovered" and the adaptive one, far
    # closer, did not. Against the common threshold the one that ends the phase closer recovers
    # no later than the other.
    controllers = record["controllers"]
    for k in range(2):
        ranked = sorted(controllers, key=lambda n: controllers[n]["phases"][k + 1]["rmse_last2"])
        times = [controllers[n]["recovery"][k]["recovery_time"] for n in ranked]
        recovered = [t for t in times if t is not None]
        assert recovered == times[: len(recovered)], (k, ranked, times)  # the recovered ones first
        assert (
            controllers["slotine_li"]["recovery"][k]["recovered"]
            and not controllers["ct_08"]["recovery"][k]["recovered"]
        )
    for name in record["controllers"]:  # the terminal's phase table covers every controller
        assert sum(line.strip().startswith(name + " ") for line in proc.stdout.splitlines()) >= 3, proc.stdout


def test_terminal_notes_non_physical_and_unidentified_estimates(tmp_path):
    # The two-link ideal case: tracking converges, the gradient law drives both links' pseudo-inertias
    # negative, and the trajectory excites fewer directions than are adapted.
    proc = _cli(
        "run", SCENARIOS / "two_link.yaml", "--out", tmp_path, "--no-plots", "--no-report", "--set", "compare=[]"
    )
    assert proc.returncode == 0, proc.stderr
    record = json.loads((tmp_path / "summary.json").read_text())
    notes = [line for line in proc.stdout.splitlines() if line.startswith("note: ")]
    for body, entry in record["diagnostics"]["physical"].items():
        if entry["min_eig_final"] < 0:
            assert any(f"final estimates of {body} are not a realizable rigid body" in n for n in notes), notes
    assert any(record["diagnostics"]["physical"][b]["min_eig_final"] < 0 for b in record["diagnostics"]["physical"])
    rank = record["diagnostics"]["excited_error"]["rank"]
    assert rank < len(record["parameters"])
    assert any(f"excites {rank} of the {len(record['parameters'])} adapted directions" in n for n in notes), notes
