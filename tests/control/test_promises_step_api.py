"""Promise: the step API has an input contract, and a bad sample never corrupts the estimates.

``StepController.step(t, q, dq)`` takes a finite ``t`` and finite ``q``, ``dq`` of shape (nv,).
A NaN or infinite sample, a wrong length, a non-number raises ``InvalidParameter`` and changes
nothing: the next good sample gives exactly the torque and estimates it would have given had
the bad one never come (one NaN used to poison every later estimate until ``reset()``).
``control_rate=True`` is refused (a bool is not a rate; it was taken as 1 Hz).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adaptrack.errors import InvalidParameter
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture(scope="module")
def prepared():
    return prepare(load_scenario(SCENARIOS / "two_link_sampled.yaml", ["simulation.duration=0.5"]))


def _samples(prepared, n=40):
    """A deterministic measured motion near the desired one: (t, q, dq) per sample."""
    traj = prepared.trajectory
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        t = k * 2e-3
        q_d, dq_d, _ = traj.evaluate(t)
        out.append((t, q_d + 0.02 * rng.standard_normal(q_d.size), dq_d + 0.05 * rng.standard_normal(q_d.size)))
    return out


BAD = {
    "q-nan": lambda q, dq: (np.array([np.nan, *q[1:]]), dq),
    "dq-inf": lambda q, dq: (q, np.array([*dq[:-1], np.inf])),
    "q-too-short": lambda q, dq: (q[:1], dq),
    "dq-a-matrix": lambda q, dq: (q, np.tile(dq, (2, 1))),
    "q-words": lambda q, dq: (["a", "b"], dq),
}


@pytest.mark.parametrize("bad", sorted(BAD))
def test_a_bad_sample_raises_and_changes_nothing(prepared, bad):
    controller = prepared.controllers[0]
    clean = controller.stepper(prepared.trajectory, 500.0)
    hit = controller.stepper(prepared.trajectory, 500.0)
    samples = _samples(prepared)
    for k, (t, q, dq) in enumerate(samples):
        expected = clean.step(t, q, dq)
        if k == 10:
            before, calls = hit.state.copy(), hit.call_count
            bad_q, bad_dq = BAD[bad](q, dq)
            with pytest.raises(InvalidParameter, match=r"^step: d?q"):
                hit.step(t, bad_q, bad_dq)
            assert np.array_equal(hit.state, before) and hit.call_count == calls  # nothing changed
        got = hit.step(t, q, dq)
        assert np.array_equal(got, expected), k  # the good samples: as if the bad one never came
        assert np.array_equal(hit.state, clean.state)
    assert np.all(np.isfinite(hit.estimates))
    assert np.max(np.abs(hit.estimates - controller.initial_state()[: hit.estimates.size])) > 0  # it adapted


@pytest.mark.parametrize("t", [float("nan"), float("inf"), True, "0.1"])
def test_a_bad_time_is_refused(prepared, t):
    ctrl = prepared.controllers[0].stepper(prepared.trajectory, 500.0)
    q, dq = prepared.simulations[0].q0, np.zeros(2)
    with pytest.raises(InvalidParameter, match="step: t must be a finite number"):
        ctrl.step(t, q, dq)
    assert ctrl.call_count == 0


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # NumPy's overflow warnings of the refused step
def test_an_overflowing_result_is_refused_and_the_estimates_kept(prepared):
    """Finite inputs whose torque overflows: an error, the states not advanced."""
    ctrl = prepared.controllers[0].stepper(prepared.trajectory, 500.0)
    before = ctrl.state.copy()
    with pytest.raises(InvalidParameter, match="not finite"):
        ctrl.step(0.0, np.array([1e308, 0.0]), np.array([1e308, 1e308]))
    assert np.array_equal(ctrl.state, before)


@pytest.mark.parametrize("rate", [True, False, float("nan"), "500", -1.0])
def test_control_rate_must_be_a_number(prepared, rate):
    with pytest.raises(InvalidParameter, match=r"control_rate must be > 0 Hz, got .* \(a finite number, not a bool\)"):
        prepared.controllers[0].stepper(prepared.trajectory, rate)


def test_reset_refuses_non_finite_estimates(prepared):
    ctrl = prepared.controllers[0].stepper(prepared.trajectory, 500.0)
    state = ctrl.state.copy()
    state[0] = np.nan
    with pytest.raises(InvalidParameter, match="state: must be finite"):
        ctrl.reset(state)
    assert np.all(np.isfinite(ctrl.state))
