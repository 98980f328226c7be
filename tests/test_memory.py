"""Memory constant in simulated duration: runs read the desired motion by chunks, results hold only the log.

The engines ask for the desired motion a chunk of steps at a time
(:meth:`~adaptrack.engines.base.Problem.desired`, the compiled drivers' contract in
:mod:`adaptrack.engines.compiled_runs`). Chunking must not change a single bit: every loop is
run here with a tiny chunk (a few steps, so a run crosses dozens of chunk boundaries, payload
switches and control instants among them) and compared exactly with the same run in one chunk.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from adaptrack import native
from adaptrack.engines import choose
from adaptrack.runner import prepare
from adaptrack.scenario import load_scenario
from adaptrack.trajectories import Fourier

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"


def _sim(name, *overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / name, ["compare=[]", *overrides]))
    return prep.simulations[0]


def _engine_usable(name):
    if name == "native":
        try:
            native.bridge(wait=True)
        except native.NativeUnavailable as exc:
            if os.environ.get("CI"):
                raise
            pytest.skip(f"no native bridge here: {exc}")


# Two payload switches inside 0.3 s (4 chunks of 7 steps apart), continuous (the body plan);
# the two-link arm with every parameter adapted (the regressor plan); and sampled at 500 Hz
# (control every 2 steps) with sensor and torque noise and saturation.
CASES = {
    "continuous_columns": ("two_link.yaml", "simulation.duration=0.2"),
    "continuous_swap": ("panda_payload_swap.yaml", "simulation.duration=0.3", "payloads.0.attach=0.031",
                        "payloads.1.attach=0.117"),
    "sampled_noisy": ("ur5_realistic.yaml", "simulation.duration=0.25", "simulation.control_rate=500"),
}


def _outcome(sim, engine_name, monkeypatch, chunk):
    import adaptrack.engines.base as base
    import adaptrack.engines.compiled_runs as compiled_runs
    import adaptrack.engines.reference as reference

    for module in (base, compiled_runs, reference):
        monkeypatch.setattr(module, "CHUNK_STEPS", chunk)
    problem = sim.problem()
    engine, plan = choose(problem, engine_name)
    return engine.run(problem, plan)


@pytest.mark.parametrize("engine_name", ["reference", "numba", "native"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_a_run_in_tiny_chunks_equals_the_run_in_one_chunk_bit_for_bit(case, engine_name, monkeypatch):
    _engine_usable(engine_name)
    sim = _sim(*CASES[case])
    if case == "sampled_noisy":
        assert sim.mode == "sampled" and sim.control_steps == 2 and not sim._ideal  # noqa: SLF001 (test)
    whole = _outcome(sim, engine_name, monkeypatch, 10**9)
    for chunk in (7, 1):
        parts = _outcome(sim, engine_name, monkeypatch, chunk)
        assert whole.divergence is None and parts.divergence is None
        assert np.array_equal(whole.states, parts.states), chunk
        assert np.array_equal(whole.torques, parts.torques), chunk
        if whole.commands is not None:
            assert np.array_equal(whole.commands, parts.commands), chunk


def test_the_problem_samples_the_desired_motion_by_chunks_with_the_bits_of_one_sample():
    sim = _sim("lesson_excitation.yaml", "simulation.duration=2.0")
    problem = sim.problem()
    n = problem.n_samples
    grid = problem.trajectory.sample(np.arange(n) * problem.dt)
    for k0, k1 in ((0, 1), (0, 7), (5, 6), (123, 1024), (n - 3, n)):
        for whole, part in zip(grid, problem.desired(k0, k1)):
            assert np.array_equal(whole[k0:k1], part)
    table = problem.desired_table(10, 14)
    assert table.shape == (9, 3 * problem.nv)
    mid = problem.desired_midpoints(10, 14)
    assert np.array_equal(table[0::2], np.hstack([g[10:15] for g in grid]))
    assert np.array_equal(table[1::2], np.hstack(mid))


def test_fourier_sampling_does_not_depend_on_how_many_instants_are_sampled_at_once():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(7, 5)), rng.normal(size=(7, 5))
    trajectory = Fourier(0.1, tuple(rng.normal(size=7)), tuple(map(tuple, a)), tuple(map(tuple, b)))
    t = np.arange(5000) * 1e-3
    q, dq, ddq = trajectory.sample(t)
    # The series itself (independently: the matrix form of the sums).
    wl = 2 * np.pi * 0.1 * np.arange(1, 6)
    arg = t[:, None] * wl
    np.testing.assert_allclose(q, np.array(trajectory.offsets) + (np.sin(arg) / wl) @ a.T - (np.cos(arg) / wl) @ b.T,
                               rtol=0, atol=1e-13)
    np.testing.assert_allclose(dq, np.cos(arg) @ a.T + np.sin(arg) @ b.T, rtol=0, atol=1e-13)
    np.testing.assert_allclose(ddq, (-np.sin(arg) * wl) @ a.T + (np.cos(arg) * wl) @ b.T, rtol=0, atol=1e-12)
    for size in (1, 2, 3, 5, 17, 4096):
        for k0 in (0, 11, 777):
            part = trajectory.sample(t[k0 : k0 + size])
            for whole, piece in zip((q, dq, ddq), part):
                assert np.array_equal(whole[k0 : k0 + size], piece), (size, k0)
    one = trajectory.evaluate(t[321])
    for whole, piece in zip((q, dq, ddq), one):
        assert np.array_equal(whole[321], piece)
