"""The integration-accuracy estimate (step doubling) against the error measured with a much finer step."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare
from adaptrack.sim.accuracy import integration_accuracy

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.mark.parametrize("dt", [0.004, 0.008])
def test_estimate_matches_the_error_against_a_16x_finer_step(dt):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(
            load_scenario(SCENARIOS / "two_link.yaml", [f"simulation.dt={dt}", "simulation.duration=8", "compare=[]"])
        )
    result = prep.simulations[0].run()
    estimate = integration_accuracy(prep.refine[0], result, method="half")
    reference = prep.refine[0](dt / 16, 8.0).run()
    assert np.isfinite(reference.q).all()
    last = result.time >= 3.0 - 1e-9
    true_q = float(np.sqrt(np.mean((result.q - reference.q[::16])[last] ** 2)))
    true_dq = float(np.sqrt(np.mean((result.dq - reference.dq[::16])[last] ** 2)))
    assert estimate["compared_over"] == [3.0, 8.0]
    assert estimate["q_error"] == pytest.approx(true_q, rel=0.1)
    assert estimate["dq_error"] == pytest.approx(true_dq, rel=0.1)
    assert estimate["warning"] is None  # adaptive tracking error >> integration error here


@pytest.mark.parametrize(("dt", "used"), [(0.001, "doubled"), (0.004, "doubled"), (0.008, "halved")])
def test_the_doubled_step_is_used_where_it_applies_and_stays_near_the_true_error(dt, used):
    # The cheap estimate (a run at 2 dt) against the error measured with a 16x finer step: biased
    # by the terms it neglects, within a factor 2 here; at 8 ms the doubled step diverges and
    # the halved step decides.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(
            load_scenario(SCENARIOS / "two_link.yaml", [f"simulation.dt={dt}", "simulation.duration=8", "compare=[]"])
        )
    result = prep.simulations[0].run()
    estimate = integration_accuracy(prep.refine[0], result)
    assert used in estimate["method"], estimate["method"]
    assert estimate["reference_dt"] == pytest.approx(2 * dt if used == "doubled" else dt / 2)
    reference = prep.refine[0](dt / 16, 8.0).run()
    last = result.time >= 3.0 - 1e-9
    true_q = float(np.sqrt(np.mean((result.q - reference.q[::16])[last] ** 2)))
    assert 0.9 * true_q < estimate["q_error"] < 2.0 * true_q
    assert estimate["warning"] is None


def test_a_doubled_step_estimate_near_the_warning_level_is_decided_by_the_halved_step(tmp_path):
    # Computed torque on the exact model at 8 ms warns (test below); at 4 ms its doubled-step
    # estimate is above half the warning level, so the halved step is run and decides.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / "two_link.yaml", ["simulation.dt=0.004", "simulation.duration=8",
                                                                  "controller.type=computed_torque", "compare=[]"]))
    result = prep.simulations[0].run()
    doubled = integration_accuracy(prep.refine[0], result, method="double")
    assert "doubled" in doubled["method"] and max(doubled["q_ratio"], doubled["dq_ratio"]) > 0.05
    chosen = integration_accuracy(prep.refine[0], result)
    assert "halved" in chosen["method"]
    assert chosen == integration_accuracy(prep.refine[0], result, method="half")


def test_warns_when_the_tracking_error_is_integration_error(tmp_path):
    # Computed torque on the exact model: after the start-up transient the tracking error is the
    # integration error itself, so the estimate is about 100 % of it and the run says so.
    proc = subprocess.run([sys.executable, "-m", "adaptrack", "run", SCENARIOS / "two_link.yaml", "--out", tmp_path,
                           "--no-plots", "--no-report", "--set", "simulation.dt=0.008", "--set",
                           "simulation.duration=8",
                           "--set", "controller.type=computed_torque", "--set", "compare=[]"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    import json

    entry = json.loads((tmp_path / "summary.json").read_text())["controllers"]["computed_torque"]["integration"]
    assert 0.5 < entry["q_ratio"] < 2.0, entry
    assert entry["warning"] and "exceeds 10%" in entry["warning"]
    assert "warning: computed_torque: integration error estimate over 3-8 s" in proc.stderr, proc.stderr


def test_absent_with_a_reason():
    prep = prepare(load_scenario(SCENARIOS / "lesson.yaml", ["simulation.duration=0.5", "outputs.diagnostics=false"]))
    outcome = prep.execute()
    assert outcome.main.integration == {"absent": "outputs.diagnostics is false"}
