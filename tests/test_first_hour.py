"""A new user's first runs: no import the run does not need, and no silent one-time wait.

- A run imports only what it uses: pandas (which pyarrow's ``pa.array`` pulls in wherever it is
  installed) and Dask are never even looked for, by the run's process or by its forked figure
  workers. The check records every *attempt* to import them (a finder first on
  ``sys.meta_path``), so it holds whether or not they are installed here.
- The first run of a fresh installation, which builds the native engine, says so once on stderr
  before it waits, and a later run says nothing of it:
  ``tests/engines/test_native.py::test_first_use_builds_once_with_a_progress_line``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import sys
record = sys.argv[1]

class Watch:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("pandas", "dask", "distributed"):
            with open(record, "a") as out:
                out.write(name + "\n")
        return None

sys.meta_path.insert(0, Watch())
from adaptrack.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


def _env(**extra: str) -> dict:
    return {**os.environ, "PYTHONPATH": str(ROOT / "src"), "MPLBACKEND": "Agg", **extra}


@pytest.mark.parametrize(
    "outputs",
    [["--no-plots", "--no-report"], [], ["--no-plots", "--set", "outputs.format=parquet"]],
    ids=["tables", "every-output", "parquet"],
)
def test_a_run_never_looks_for_pandas_or_dask(tmp_path, outputs):
    record = tmp_path / "attempts.txt"
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            PROBE,
            str(record),
            "run",
            "lesson",
            "--quiet",
            "--out",
            str(tmp_path / "out"),
            *outputs,
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out" / "summary.json").is_file()
    assert not record.exists(), record.read_text()


def test_png_figures_only_on_request(tmp_path):
    base = [
        sys.executable,
        "-m",
        "adaptrack",
        "run",
        "two_link",
        "--quiet",
        "--no-report",
        "--set",
        "simulation.duration=0.2",
    ]
    default = subprocess.run(
        [*base, "--out", str(tmp_path / "a")], capture_output=True, text=True, cwd=tmp_path, env=_env(), timeout=600
    )
    assert default.returncode == 0, default.stderr
    assert (tmp_path / "a" / "summary.json").is_file() and not list((tmp_path / "a").glob("*.png"))
    asked = subprocess.run(
        [*base, "--plots", "--out", str(tmp_path / "b")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=_env(),
        timeout=600,
    )
    assert asked.returncode == 0, asked.stderr
    from adaptrack.outputs.figures.registry import figure_names

    assert sorted(p.stem for p in (tmp_path / "b").glob("*.png")) == sorted(figure_names())


def test_a_sweeps_runs_compute_only_what_its_table_uses(monkeypatch):
    """No diagnostics and no integration-accuracy estimate in a sweep's run, unless its ``set`` asks."""
    from adaptrack.sim import accuracy, simulation
    from adaptrack.sweeps import sweep

    calls = {"diagnostics": 0, "accuracy": 0}
    real_diagnostics, real_accuracy = simulation.Simulation.compute_diagnostics, accuracy.integration_accuracy

    def diagnostics(self, *args, **kwargs):
        calls["diagnostics"] += 1
        return real_diagnostics(self, *args, **kwargs)

    def estimate(*args, **kwargs):
        calls["accuracy"] += 1
        return real_accuracy(*args, **kwargs)

    monkeypatch.setattr(simulation.Simulation, "compute_diagnostics", diagnostics)
    monkeypatch.setattr(accuracy, "integration_accuracy", estimate)
    base = str(ROOT / "scenarios" / "two_link.yaml")
    row = sweep.run_one(base, ["simulation.duration=0.2", "compare=[]"])
    assert row["status"] == "ok" and row["slotine_li.rmse"] > 0, row
    assert calls == {"diagnostics": 0, "accuracy": 0}
    row = sweep.run_one(base, ["simulation.duration=0.2", "compare=[]", "outputs.diagnostics=true"])
    assert row["status"] == "ok" and calls["diagnostics"] == 1 and calls["accuracy"] == 1, (row, calls)
