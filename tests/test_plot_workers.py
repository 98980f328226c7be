"""Figures drawn by forked workers (adaptrack.plot_workers): the same bytes, nothing left behind."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from adaptrack.plot_render import png_bytes, render_matplotlib
from adaptrack.plot_workers import PlotWorkers, usable_cores
from adaptrack.plots import outcome_specs
from adaptrack.runner import prepare
from adaptrack.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def specs():
    outcome = prepare(load_scenario(ROOT / "scenarios" / "lesson.yaml", ["simulation.duration=2"])).execute()
    return outcome_specs(outcome)


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state in ("Z", "X")


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(entry.name))
            except OSError:
                continue
    return out


def test_workers_draw_the_same_png_bytes_as_the_run_itself(specs):
    expected = {spec.filename: png_bytes(render_matplotlib(spec)) for spec in specs}
    with PlotWorkers(2) as workers:
        first = workers.pid
        workers.submit(specs)
        got = workers.collect()
    assert list(got) == list(expected)  # in the order submitted
    assert got == expected
    assert _gone(first)


def test_without_workers_collect_draws_here(specs):
    with PlotWorkers(0) as workers:
        assert workers.pid is None
        workers.submit(specs[:2])
        got = workers.collect()
    assert got == {s.filename: png_bytes(render_matplotlib(s)) for s in specs[:2]}


def test_a_dead_worker_s_figures_are_drawn_by_the_run(specs):
    workers = PlotWorkers(2)
    try:
        deadline = time.monotonic() + 30
        while len(_children(workers.pid)) < 1 and time.monotonic() < deadline:  # the second worker is forked
            time.sleep(0.01)
        family = [workers.pid, *_children(workers.pid)]
        assert len(family) == 2
        os.kill(workers.pid, signal.SIGKILL)  # the first worker; the second dies with it
        workers.submit(specs)
        got = workers.collect()
    finally:
        workers.close()
    assert got == {s.filename: png_bytes(render_matplotlib(s)) for s in specs}
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and not all(_gone(pid) for pid in family):
        time.sleep(0.02)
    assert all(_gone(pid) for pid in family)


def test_closing_before_collecting_kills_the_workers(specs):
    workers = PlotWorkers(2)
    time.sleep(0.5)
    family = [workers.pid, *_children(workers.pid)]
    workers.submit(specs)
    started = time.monotonic()
    workers.close()
    assert time.monotonic() - started < 5
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and not all(_gone(pid) for pid in family):
        time.sleep(0.02)
    assert all(_gone(pid) for pid in family)


def test_one_core_gets_no_workers(monkeypatch):
    import adaptrack.plot_workers as module

    monkeypatch.setattr(module, "usable_cores", lambda: 1)
    assert PlotWorkers.for_figures(7).pid is None
    monkeypatch.setattr(module, "usable_cores", lambda: 8)
    workers = PlotWorkers.for_figures(3)
    try:
        assert workers.pid is not None and workers.count == 3
    finally:
        workers.close()
    assert usable_cores() >= 1


def _same_spec(a, b) -> bool:
    import numpy as np

    if (a.key, a.title, a.caption, a.xlabel, a.events) != (b.key, b.title, b.caption, b.xlabel, b.events):
        return False
    if len(a.panels) != len(b.panels):
        return False
    for pa, pb in zip(a.panels, b.panels):
        if (pa.ylabel, pa.log, pa.note, len(pa.traces)) != (pb.ylabel, pb.log, pb.note, len(pb.traces)):
            return False
        for ta, tb in zip(pa.traces, pb.traces):
            if (ta.label, ta.color, ta.dash, ta.width, ta.group, ta.role, ta.legend) != \
                    (tb.label, tb.color, tb.dash, tb.width, tb.group, tb.role, tb.legend):
                return False
            if not (np.array_equal(ta.x, tb.x) and np.array_equal(ta.y, tb.y, equal_nan=True)):
                return False
    return True


def test_figures_of_the_controller_under_test_alone_are_those_of_the_whole_run():
    """What the run draws early (while its baselines run) is what it would draw at the end."""
    from adaptrack.plots import MAIN_ONLY_PLOTS, prepared_specs

    prepared = prepare(load_scenario(ROOT / "scenarios" / "panda_payload.yaml", ["simulation.duration=5"]))
    early = {}

    def on_result(name, result):
        if name == prepared.controllers[0].name:
            early.update({s.key: s for s in prepared_specs(prepared, {name: result}, MAIN_ONLY_PLOTS)})

    outcome = prepared.execute(on_result=on_result)
    assert len(outcome.results) == 2 and sorted(early) == sorted(MAIN_ONLY_PLOTS)
    late = {s.key: s for s in outcome_specs(outcome, MAIN_ONLY_PLOTS)}
    assert all(_same_spec(early[key], late[key]) for key in MAIN_ONLY_PLOTS)
    assert not _same_spec(early["estimates"], late["identification"])  # the comparison can fail
    with PlotWorkers(2) as workers:  # submitted in two goes, as the run does
        workers.submit(list(early.values()))
        rest = [s for s in outcome_specs(outcome) if s.filename not in workers.submitted]
        workers.submit(rest)
        got = workers.collect()
    assert got == {s.filename: png_bytes(render_matplotlib(s)) for s in [*early.values(), *rest]}
