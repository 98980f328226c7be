"""Figures drawn by forked workers (adaptrack.outputs.workers): the same bytes, nothing left behind."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from adaptrack.outputs.figures.registry import figure_names
from adaptrack.outputs.plots import outcome_specs
from adaptrack.outputs.render import png_bytes, render_matplotlib
from adaptrack.outputs.workers import PlotWorkers, usable_cores
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

ROOT = Path(__file__).resolve().parents[2]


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
    import adaptrack.outputs.workers as module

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
            if (ta.label, ta.color, ta.dash, ta.width, ta.group, ta.role, ta.legend) != (
                tb.label,
                tb.color,
                tb.dash,
                tb.width,
                tb.group,
                tb.role,
                tb.legend,
            ):
                return False
            if not (np.array_equal(ta.x, tb.x) and np.array_equal(ta.y, tb.y, equal_nan=True)):
                return False
    return True


def test_figures_drawn_early_are_those_of_the_whole_run(tmp_path):
    """What the run hands its workers while it still simulates (the controller under test's own
    figures after its run, the others after the last controller's) is what it would draw at the
    end; the run's files are those of a run drawn in its own process."""
    from adaptrack.outputs.figures.registry import figure_entries
    from adaptrack.outputs.run_outputs import write_outputs

    main_only = {k for k, entry in figure_entries().items() if entry.main_only}

    class Recording(PlotWorkers):
        def __init__(self, count):
            super().__init__(count)
            self.batches = []

        def submit(self, specs):
            self.batches.append(list(specs))
            super().submit(specs)

    def run(out):
        return prepare(
            load_scenario(
                ROOT / "scenarios" / "panda_payload.yaml",
                ["simulation.duration=3", f"outputs.plots=[{','.join(figure_names())}]"],
            ),
            tmp_path / out,
        )

    prepared = run("early")
    with Recording(2) as workers:
        outcome = prepared.execute(on_result=workers.on_result(prepared))
        assert len(outcome.results) == 2
        first, rest = ({s.key for s in batch} for batch in workers.batches)
        assert first == main_only and rest == set(figure_names()) - main_only
        late = {s.key: s for s in outcome_specs(outcome)}
        early = [s for batch in workers.batches for s in batch]
        assert all(_same_spec(s, late[s.key]) for s in early)
        assert not _same_spec(late["estimates"], late["identification"])  # the comparison can fail
        written = write_outputs(outcome, report=False, workers=workers)
        assert len(workers.batches) == 3 and workers.batches[2] == []  # nothing left to draw at the end
    serial = run("serial").execute()
    written_serial = write_outputs(serial, report=False)
    pngs = [p for p in written if p.suffix == ".png"]
    assert (
        [p.name for p in pngs]
        == [p.name for p in written_serial if p.suffix == ".png"]
        == [f"{k}.png" for k in figure_names()]
    )
    for mine, theirs in zip(pngs, (p for p in written_serial if p.suffix == ".png")):
        assert mine.read_bytes() == theirs.read_bytes(), mine.name


def test_no_process_to_be_had_means_no_workers(monkeypatch, specs):
    def refuse():
        raise BlockingIOError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(os, "fork", refuse)
    with PlotWorkers(2) as workers:
        assert workers.count == 0 and workers.pid is None
        workers.submit(specs[:1])
        assert workers.collect() == {specs[0].filename: png_bytes(render_matplotlib(specs[0]))}


class _Slow:
    """A job that takes a while in a worker (the report's scene does, ~2 s on Panda)."""

    filename = "slow.job"
    cost = 1 << 30

    def render(self) -> bytes:
        started = time.time()
        time.sleep(2.0)
        return f"{started} {time.time()}".encode()


class _Quick:
    filename = "quick.job"
    cost = 1

    def render(self) -> bytes:
        return f"{time.time()}".encode()


def test_a_job_submitted_while_another_is_drawn_goes_to_the_idle_worker():
    """The feeder waits on busy workers; a later submit must wake it (else it waited for the slow job)."""
    with PlotWorkers(2) as workers:
        if workers.count < 2:
            pytest.skip("two workers could not be started")
        workers.submit([_Slow()])
        time.sleep(0.3)  # the slow job is out; the feeder waits on it
        workers.submit([_Quick()])
        done = workers.collect()
    slow_start, slow_end = map(float, done["slow.job"].split())
    quick = float(done["quick.job"])
    assert quick < slow_end - 1.0, (quick - slow_start, slow_end - slow_start)


def test_the_report_scene_drawn_by_a_worker_is_the_one_drawn_here():
    """The report's 3-D animation (report.SceneJob) built in a worker equals the one built here:
    the same meta and the same meshcat commands, byte for byte but for meshcat's object uuids."""
    import base64
    import gzip
    import json
    import re

    from adaptrack.outputs.report import SceneJob

    prepared = prepare(load_scenario(ROOT / "scenarios" / "panda_payload.yaml", ["simulation.duration=3"]))
    with PlotWorkers(2) as workers:
        outcome = prepared.execute(on_result=workers.on_result(prepared, scene=True))
        assert SceneJob.filename in workers.submitted
        theirs = json.loads(workers.collect()[SceneJob.filename])
    mine = json.loads(SceneJob(prepared, outcome.main).render())
    assert theirs["meta"] == mine["meta"]
    uuid = re.compile(rb"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
    commands = [
        [uuid.sub(b"uuid", base64.b64decode(c)) for c in json.loads(gzip.decompress(base64.b64decode(x["blob"])))]
        for x in (theirs, mine)
    ]
    assert len(commands[0]) > 10 and commands[0] == commands[1]
