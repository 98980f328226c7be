"""``outputs.every`` (decimation) and ``outputs.format: csv | parquet``: the files hold the logged
values bit for bit, the rows kept are the documented ones, and the metrics do not change."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from adaptrack.cli.main import main
from adaptrack.io.tables import decimation, parquet_bytes
from adaptrack.outputs.run_outputs import write_outputs
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


def run(name: str, out: Path, *overrides: str):
    outcome = prepare(load_scenario(SCENARIOS / f"{name}.yaml", ["simulation.duration=2.0", *overrides]), out).execute()
    write_outputs(outcome, plots=False, report=False)
    return outcome


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    data = np.array([[float(v) if v else math.nan for v in line.split(",")] for line in lines[1:]])
    return lines[0].split(","), data


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return (
        a.shape == b.shape
        and np.array_equal(np.isnan(a), np.isnan(b))
        and a[~np.isnan(a)].tobytes() == b[~np.isnan(b)].tobytes()
    )


def test_decimation_keeps_every_kth_row_and_the_last():
    assert decimation(10, 1).tolist() == list(range(10))
    assert decimation(10, 3).tolist() == [0, 3, 6, 9]
    assert decimation(11, 3).tolist() == [0, 3, 6, 9, 10]
    assert decimation(5, 100).tolist() == [0, 4]
    assert decimation(0, 4).tolist() == []
    with pytest.raises(ValueError, match="every must be >= 1"):
        decimation(5, 0)


def test_parquet_columns_are_the_csv_columns_as_doubles_with_nan_as_null():
    data = np.array([[0.0, 1.5, math.nan], [0.001, -0.0, 2.0]])
    table = pq.read_table(pa.BufferReader(parquet_bytes(["time", "q_j", "V"], data, {"every": "1"})))
    assert table.column_names == ["time", "q_j", "V"]
    assert all(field.type == pa.float64() for field in table.schema)
    assert table.column("V").null_count == 1
    assert table.schema.metadata[b"every"] == b"1"
    back = np.column_stack([table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names])
    assert same_bits(back, data)


def test_parquet_run_holds_the_same_values_as_the_csv_run(tmp_path):
    as_csv = run("lesson", tmp_path / "csv")
    run("lesson", tmp_path / "pq", "outputs.format=parquet")
    header, data = read_csv(tmp_path / "csv" / "trajectory.csv")
    table = pq.read_table(tmp_path / "pq" / "trajectory.parquet")
    assert table.column_names == header
    back = np.column_stack([table.column(c).to_numpy(zero_copy_only=False) for c in header])
    assert same_bits(back, data)
    assert same_bits(back, as_csv.main.columns()[1])  # and both are the logged arrays
    names = sorted(p.name for p in (tmp_path / "pq").iterdir())
    assert "trajectory.csv" not in names and "diagnostics.parquet" in names and "lesson_results.csv" in names
    summary = json.loads((tmp_path / "pq" / "summary.json").read_text())
    assert summary["controllers"]["slotine_li"]["file"] == "trajectory.parquet"
    assert "csv" not in summary["controllers"]["slotine_li"]  # a key that does not apply is absent
    assert summary["outputs"] == {"format": "parquet", "every": 1, "rows_written": 2001}


def test_every_writes_the_kept_rows_exactly_and_leaves_the_metrics_alone(tmp_path):
    full = run("lesson", tmp_path / "full")
    run("lesson", tmp_path / "every", "outputs.every=7")
    _, all_rows = read_csv(tmp_path / "full" / "trajectory.csv")
    header, kept = read_csv(tmp_path / "every" / "trajectory.csv")
    rows = decimation(len(all_rows), 7)
    assert rows[-1] == len(all_rows) - 1 and len(rows) == math.ceil(2001 / 7) + 1
    assert same_bits(kept, all_rows[rows])
    _, lesson_full = read_csv(tmp_path / "full" / "lesson_results.csv")
    _, lesson_kept = read_csv(tmp_path / "every" / "lesson_results.csv")
    assert same_bits(lesson_kept, lesson_full[rows])
    a = json.loads((tmp_path / "full" / "summary.json").read_text())
    b = json.loads((tmp_path / "every" / "summary.json").read_text())
    assert a["controllers"]["slotine_li"]["rmse"] == b["controllers"]["slotine_li"]["rmse"] == full.main.metrics().rmse
    assert b["outputs"] == {"format": "csv", "every": 7, "rows_written": len(rows)}
    assert (tmp_path / "every" / "trajectory.csv").stat().st_size < (
        tmp_path / "full" / "trajectory.csv"
    ).stat().st_size / 6


@pytest.mark.parametrize(
    "override, message",
    [
        ("outputs.every=0", "outputs.every: Input should be greater than or equal to 1"),
        ("outputs.every=2.5", "outputs.every"),
        ("outputs.every=true", "outputs.every: must be a number, got a boolean"),
        ("outputs.format=hdf5", "outputs.format: got 'hdf5'; allowed values: 'csv' or 'parquet'"),
    ],
)
def test_bad_outputs_settings_are_one_line_and_write_nothing(override, message, tmp_path, capsys):
    code = main(["run", str(SCENARIOS / "lesson.yaml"), "--set", override, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "o").exists()
