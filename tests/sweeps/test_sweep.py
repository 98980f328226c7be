"""adaptrack sweep: a real local Dask cluster (2 worker processes), failures kept, exact metrics."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from adaptrack.cli.main import main  # noqa: E402
from adaptrack.scenario.files import load_scenario  # noqa: E402
from adaptrack.scenario.runner import prepare  # noqa: E402
from adaptrack.sweeps.sweep import expand, load_sweep, run_sweep
from adaptrack.sweeps.table import read_table  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TWO_LINK = ROOT / "scenarios" / "two_link.yaml"

SWEEP = f"""
name: two_link_gamma
base: {TWO_LINK}
set:
  simulation.duration: 1.0
  compare: [computed_torque]
grid:
  controller.adaptation.gamma: [0.5, 2.0, 1.0e12, 1.0]   # 1e12: diverges within a few steps
outputs:
  plots: [{{x: controller.adaptation.gamma, y: rmse}}]
"""


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    path = folder / "two_link_gamma.yaml"
    path.write_text(SWEEP)
    file = load_sweep(path)
    table = run_sweep(file.sweep, folder / "out", base_dir=folder, workers=2, progress=False, name=file.name)
    return file, table, folder / "out"


def test_every_run_has_a_row_and_the_diverged_one_is_marked(swept):
    file, table, out = swept
    assert [row["run"] for row in table] == [0, 1, 2, 3]
    assert [row["status"] for row in table] == ["ok", "ok", "diverged", "ok"]
    bad = table[2]
    assert bad["complete"] is False and bad["slotine_li.completed"] is False
    assert "diverged" in bad["message"] and "slotine_li" in bad["message"]
    assert bad["computed_torque.completed"] is True  # the baseline of that run still ran
    assert all(row["complete"] for i, row in enumerate(table) if i != 2)
    assert len({row["worker_pid"] for row in table}) >= 1
    on_disk = read_table(out / "results.csv")
    assert len(on_disk) == 4 and on_disk[2]["status"] == "diverged"
    assert (out / "sweep.json").is_file()
    assert (out / "rmse_vs_controller_adaptation_gamma.png").stat().st_size > 1000


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the diverging run overflows
def test_results_equal_running_each_scenario_alone(swept):
    file, table, out = swept
    on_disk = read_table(out / "results.csv")
    for run, row, written in zip(expand(file.sweep), table, on_disk):
        outcome = prepare(load_scenario(TWO_LINK, run.overrides)).execute()
        for name, result in outcome.results.items():
            m = result.metrics(5.0)  # the sweep column is the last 5 s, whatever the run's headline window
            for key, value in (("rmse", m.rmse), ("rmse_last5", m.rmse_last), ("max_abs_error", m.max_abs_error)):
                got = row[f"{name}.{key}"]
                assert got == value or (math.isnan(got) and math.isnan(value)), (run.index, name, key)
                assert written[f"{name}.{key}"] == got  # the CSV round-trips exactly
            assert row[f"{name}.completed"] == result.completed


@pytest.mark.parametrize(
    "text, field",
    [
        ("base: {base}\ngrid: {{payloads.0.mass: [1.0]}}\ngird: {{}}\n", "gird"),
        ("base: {base}\n", "(top level)"),
        ("grid: {{seed: [1]}}\n", "base"),
        ("base: {base}\ngrid: {{seed: {{linspace: [0, 1]}}}}\n", "grid.seed"),
        ("base: {base}\nmonte_carlo: {{runs: 3, vary: {{seed: {{uniform: [1, 0]}}}}}}\n", "monte_carlo.vary.seed"),
        ("base: {base}\nset: {{seed: 1}}\ngrid: {{seed: [1, 2]}}\n", "(top level)"),
        ("base: nowhere.yaml\ngrid: {{seed: [1]}}\n", "base"),
    ],
)
def test_bad_sweep_files_exit_2_naming_the_field(tmp_path, capsys, text, field):
    path = tmp_path / "bad.yaml"
    path.write_text(text.format(base=TWO_LINK))
    assert main(["sweep", str(path), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("adaptrack: error: ")
    assert f"{path}" in err and f" {field}: " in err


def test_a_wrong_override_key_fails_before_any_run(tmp_path, capsys):
    path = tmp_path / "bad_key.yaml"
    path.write_text(f"base: {TWO_LINK}\ngrid: {{controller.gains.K_X: [1.0, 2.0]}}\n")
    assert main(["sweep", str(path), "--workers", "1", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "controller.gains.K_X" in err and "unknown key" in err
    assert not (tmp_path / "out").exists()
