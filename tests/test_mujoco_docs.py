"""docs/mujoco.md and the step-API example of docs/engines.md: the code runs, the tables are the committed results."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "mujoco.md").read_text()


def _benchmark(name: str):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        return __import__(name)
    finally:
        sys.path.pop(0)


def test_engines_doc_step_api_example_runs_and_adapts(monkeypatch):
    text = (ROOT / "docs" / "engines.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S) if ".stepper(" in b)
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    exec(compile(block, "docs/engines.md", "exec"), namespace)
    ctrl, arm = namespace["ctrl"], namespace["arm"]
    assert ctrl.call_count == 2000 and 0 < ctrl.worst_call_time < 1.0
    assert np.isfinite(arm.q).all()
    # The 2 kg box: the link mass estimate moved from the nominal 1.49552 kg towards 3.49552 kg.
    assert ctrl.parameter_names[0] == "panda_link7.m" and ctrl.estimates[0] > 2.0


def test_realtime_example_reports_misses_and_jitter():
    proc = subprocess.run(
        [sys.executable, str(ROOT / "docs/examples/realtime_mujoco.py"), "--seconds", "0.3"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "300 iterations at 1000 Hz" in out
    assert re.search(r"deadline misses: \d+ \(\d+\.\d\d %\)", out)
    assert re.search(r"wake-up jitter: median [\d.]+ us, p99 [\d.]+ us, max [\d.]+ us", out)
    rmse = float(re.search(r"tracking RMSE: ([\d.]+) rad", out).group(1))
    assert 0 < rmse < 0.05


def test_step_time_table_is_the_committed_benchmark():
    report = json.loads((ROOT / "benchmarks" / "step_api.json").read_text())
    assert _benchmark("step_api").markdown(report) in DOC
    assert report["rows"]["slotine_li (compiled)"]["calls"] >= 10000


def test_comparison_table_is_the_committed_benchmark():
    rows = json.loads((ROOT / "benchmarks" / "mujoco_comparison.json").read_text())["rows"]
    assert _benchmark("mujoco_comparison").table(rows) in DOC
    assert all(row["completed"] for row in rows)


def test_mujoco_vs_peer_tables_are_the_committed_benchmark():
    report = json.loads((ROOT / "benchmarks" / "mujoco_vs_peer.json").read_text())
    assert _benchmark("mujoco_vs_peer").markdown(report) in DOC
    assert set(report["plans"]["adaptrack (native)"]["plans"].values()) == {"mujoco/native_step"}
    assert set(report["plans"]["adaptrack (ADAPTRACK_NATIVE=off)"]["plans"].values()) == {"mujoco/step_api"}
