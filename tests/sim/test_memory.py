"""Memory constant in simulated duration: runs read the desired motion by chunks, results hold only the log.

The engines ask for the desired motion a chunk of steps at a time
(:meth:`~adaptrack.engines.base.Problem.desired`, the compiled drivers' contract in
:mod:`adaptrack.engines.compiled_runs`). Chunking must not change a single bit: every loop is
run here with a tiny chunk (a few steps, so a run crosses dozens of chunk boundaries, payload
switches and control instants among them) and compared exactly with the same run in one chunk.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import native_bridge_or_skip

from adaptrack.control.trajectories import Fourier
from adaptrack.engines import choose
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def _sim(name, *overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / name, ["compare=[]", *overrides]))
    return prep.simulations[0]


def _engine_usable(name):
    if name == "native":
        native_bridge_or_skip()


# Two payload switches inside 0.3 s (4 chunks of 7 steps apart), continuous (the body plan);
# the two-link arm with every parameter adapted (the regressor plan); and sampled at 500 Hz
# (control every 2 steps) with sensor and torque noise and saturation.
CASES = {
    "continuous_columns": ("two_link.yaml", "simulation.duration=0.2"),
    "continuous_swap": (
        "panda_payload_swap.yaml",
        "simulation.duration=0.3",
        "payloads.0.attach=0.031",
        "payloads.1.attach=0.117",
    ),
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


@pytest.mark.parametrize("engine_name", ["reference", "native"])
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
    np.testing.assert_allclose(
        q, np.array(trajectory.offsets) + (np.sin(arg) / wl) @ a.T - (np.cos(arg) / wl) @ b.T, rtol=0, atol=1e-13
    )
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


# -- what a run's outputs cost: the log, plus blocks ------------------------------------------------


def _output_stage_peaks(duration, tmp_path, monkeypatch):
    """Peaks of Python-traced memory [bytes] while a Panda run of ``duration`` s writes its outputs.

    Two windows: the whole of ``write_outputs`` (files, summary, manifest), and the summary and
    the trajectory table alone (without the manifest's constant read buffer, which would hide
    a short run's per-sample costs).
    """
    import tracemalloc

    import adaptrack.io.tables as table_format
    import adaptrack.sim.signals as run_signals
    from adaptrack.outputs.run_outputs import summary, write_outputs

    monkeypatch.setattr(table_format, "CHUNK_ROWS", 500)  # blocks much shorter than the run
    monkeypatch.setattr(run_signals, "BLOCK_ROWS", 500)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(
            load_scenario(
                SCENARIOS / "panda_payload.yaml",
                ["compare=[]", f"simulation.duration={duration}", "outputs.diagnostics=false"],
            ),
            tmp_path / f"run{duration:g}",
        )
    outcome = prep.execute()
    write_outputs(outcome, plots=False)  # once first: imports and caches are not the run's
    peaks = []
    for stage in ("write_outputs", "summary_and_table"):
        tracemalloc.start()
        try:
            base = tracemalloc.get_traced_memory()[0]
            if stage == "write_outputs":
                write_outputs(outcome, plots=False)
            else:
                summary(outcome)
                header, rows = outcome.main.table()
                table_format.write_table_file(tmp_path / "table.csv", header, rows, "csv")
            peaks.append(tracemalloc.get_traced_memory()[1] - base)
        finally:
            tracemalloc.stop()
    return peaks, len(outcome.main.time)


def test_writing_a_runs_outputs_holds_no_full_length_derived_array(tmp_path, monkeypatch):
    """The CSV, summary and lesson outputs read the derived signals by blocks.

    Growth of the output stage's peak with the number of samples (two durations, so the fixed
    costs cancel), bound 48 bytes per sample. Panda's error is 56 bytes per sample (7 joints);
    the RMSEs of summary.json materialize it once, alone (NumPy's mean over the whole array,
    kept for its bits), which stays under the blocks' own constant peak here (measured growth
    ~17 bytes per sample). Two derived arrays at full length at once (measured: 101), or the
    whole CSV table (480 bytes per sample; measured: 725 through ``columns()``), break it.
    """
    short, n_short = _output_stage_peaks(5.0, tmp_path, monkeypatch)
    long, n_long = _output_stage_peaks(15.0, tmp_path, monkeypatch)
    for stage, a, b in zip(("write_outputs", "summary and table"), short, long):
        growth = (b - a) / (n_long - n_short)
        assert growth <= 48.0, f"{stage}: the peak grows by {growth:.0f} bytes per sample"


def test_result_signals_are_the_derived_arrays_of_the_log():
    """The signals computed on access equal the formulas on the logged state, by rows and whole."""
    sim = _sim("panda_payload_swap.yaml", "simulation.duration=0.5", "payloads.0.attach=0.2", "payloads.1.attach=0.35")
    result = sim.run()
    n = len(result.time)
    q_d, dq_d, _ = sim.trajectory.sample(np.arange(n) * sim.dt)
    lam = sim.controller.gains.Lambda
    e = result.q - q_d
    np.testing.assert_array_equal(np.asarray(result.q_d), q_d)
    np.testing.assert_array_equal(np.asarray(result.dq_d), dq_d)
    np.testing.assert_array_equal(np.asarray(result.e), e)
    np.testing.assert_allclose(np.asarray(result.s), (result.dq - dq_d) + e @ lam.T, rtol=0, atol=1e-15)
    truth = np.array([sim.controller.parameterization.from_full(t) for t in sim.plant.theta])
    np.testing.assert_array_equal(np.asarray(result.theta_true), truth[result.phase])
    assert not np.array_equal(result.theta_true[0], result.theta_true[-1])  # two payload phases apart
    # Indexing: rows, slices, masks, columns, negative indices; arithmetic on the whole.
    np.testing.assert_array_equal(result.e[17], e[17])
    np.testing.assert_array_equal(result.e[-1], e[-1])
    np.testing.assert_array_equal(result.e[3:40:7], e[3:40:7])
    np.testing.assert_array_equal(result.e[:, 2], e[:, 2])
    np.testing.assert_array_equal(result.e[result.time > 0.4], e[result.time > 0.4])
    np.testing.assert_array_equal(result.e[[5, 1, -2]], e[[5, 1, -2]])
    assert result.e.shape == e.shape and len(result.e) == n
    np.testing.assert_array_equal(result.e**2, e**2)
    assert result.e.max() == e.max()
    np.testing.assert_array_equal(result.columns()[1], np.asarray(result.table()[1]))
    with pytest.raises(IndexError):
        result.e[n]


def test_check_defers_the_fourier_optimisation_and_says_so(capsys):
    from adaptrack.cli.main import main

    overrides = ["trajectory.optimize.iterations=100000", "trajectory.optimize.time_budget=3600"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        prep = prepare(load_scenario(SCENARIOS / "lesson_excitation.yaml", overrides), optimize=False)
    info = prep.trajectory.optimization
    assert info["deferred"] and info["evaluations"] == 1
    args = ["check", str(SCENARIOS / "lesson_excitation.yaml")]
    for item in overrides:
        args += ["--set", item]
    assert main(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].endswith("ok (lesson_link, 1 DOF; controllers: slotine_li)")
    assert out[1].startswith(
        "note: trajectory.optimize not run by check (run optimises the Fourier coefficients: "
        "at most 100000 evaluations, time budget 3600 s)"
    )
