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
    last = result.time >= 4.0 - 1e-9
    true_q = float(np.sqrt(np.mean((result.q - reference.q[::16])[last] ** 2)))
    true_dq = float(np.sqrt(np.mean((result.dq - reference.dq[::16])[last] ** 2)))
    assert estimate["compared_over"] == [4.0, 8.0]  # an 8 s run's headline window is its last half
    assert estimate["q_error"] == pytest.approx(true_q, rel=0.1)
    assert estimate["dq_error"] == pytest.approx(true_dq, rel=0.1)
    assert estimate["warning"] is None  # adaptive tracking error >> integration error here


@pytest.mark.parametrize("dt", [0.001, 0.004, 0.008])
def test_the_estimate_stays_near_the_true_error(dt):
    # The estimate (the doubled step where a 4 dt run confirms RK4's order, else the halved one)
    # against the error measured with a 16x finer step, over the span it compares.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(
            load_scenario(SCENARIOS / "two_link.yaml", [f"simulation.dt={dt}", "simulation.duration=8", "compare=[]"])
        )
    result = prep.simulations[0].run()
    estimate = integration_accuracy(prep.refine[0], result)
    reference = prep.refine[0](dt / 16, 8.0).run()
    last = result.time >= estimate["compared_over"][0] - 1e-9
    true_q = float(np.sqrt(np.mean((result.q - reference.q[::16])[last] ** 2)))
    assert 0.8 * true_q < estimate["q_error"] < 1.25 * true_q, (estimate["method"], estimate["q_error"], true_q)
    assert estimate["warning"] is None


def test_the_estimate_is_not_fooled_by_a_doubled_step_outside_rk4s_asymptotic_range():
    # The book's two-link arm at 2 ms: 4 ms is still stable but not in RK4's asymptotic range for
    # PD's fast mode, and the fixed Richardson factor 1/15 made the doubled-step estimate 136x the
    # true error (2.3x for Slotine-Li); a 4 dt run shows the order is not 4 and the halved step
    # decides. Every controller within 25 % of the error measured with a 16x finer step.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / "slotine_li_two_link.yaml", ["simulation.dt=0.002"]))
    for index, sim in enumerate(prep.simulations):
        result = sim.run()
        estimate = integration_accuracy(prep.refine[index], result)
        reference = prep.refine[index](0.002 / 16, 3.0).run()
        last = result.time >= estimate["compared_over"][0] - 1e-9
        for key, signal in (("q_error", "q"), ("dq_error", "dq")):
            error = getattr(result, signal) - getattr(reference, signal)[::16]
            true = float(np.sqrt(np.mean(error[last] ** 2)))
            assert 0.8 * true < estimate[key] < 1.25 * true, (sim.controller.name, key, estimate[key], true)


def test_a_doubled_step_estimate_near_the_warning_level_is_decided_by_the_halved_step(tmp_path):
    # Computed torque on the exact model at 8 ms warns (test below); at 4 ms its doubled-step
    # estimate is above half the warning level, so the halved step is run and decides.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(
            load_scenario(
                SCENARIOS / "two_link.yaml",
                ["simulation.dt=0.004", "simulation.duration=8", "controller.type=computed_torque", "compare=[]"],
            )
        )
    result = prep.simulations[0].run()
    doubled = integration_accuracy(prep.refine[0], result, method="double")
    assert "doubled" in doubled["method"] and max(doubled["q_ratio"], doubled["dq_ratio"]) > 0.05
    chosen = integration_accuracy(prep.refine[0], result)
    assert "halved" in chosen["method"]
    half = integration_accuracy(prep.refine[0], result, method="half")
    assert chosen["observed_ratio"] == pytest.approx(16.0, rel=0.5)  # in the asymptotic range, but near the warning
    assert {**chosen, "observed_ratio": None} == half


def test_warns_when_the_tracking_error_is_integration_error(tmp_path):
    # Computed torque on the exact model: after the start-up transient the tracking error is the
    # integration error itself, so the estimate is about 100 % of it and the run says so.
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "adaptrack",
            "run",
            SCENARIOS / "two_link.yaml",
            "--out",
            tmp_path,
            "--no-plots",
            "--no-report",
            "--set",
            "simulation.dt=0.008",
            "--set",
            "simulation.duration=8",
            "--set",
            "controller.type=computed_torque",
            "--set",
            "compare=[]",
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    import json

    entry = json.loads((tmp_path / "summary.json").read_text())["controllers"]["computed_torque"]["integration"]
    assert 0.5 < entry["q_ratio"] < 2.0, entry
    assert entry["warning"] and "exceeds 10%" in entry["warning"]
    assert "warning: computed_torque: integration error estimate over 4-8 s" in proc.stderr, proc.stderr


def test_absent_with_a_reason():
    prep = prepare(load_scenario(SCENARIOS / "lesson.yaml", ["simulation.duration=0.5", "outputs.diagnostics=false"]))
    outcome = prep.execute()
    assert outcome.main.integration == {"absent": "outputs.diagnostics is false"}
