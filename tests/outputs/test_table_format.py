"""The CSV formatter: every double reads back bit for bit, with the fewest digits that do."""

from __future__ import annotations

import io
import math
import re
from pathlib import Path

import numpy as np
import pytest

from adaptrack.io.tables import csv_bytes


def digits(token: str) -> int:
    """Significant decimal digits of a float token (``-0.00012`` -> 2, ``1.5e+22`` -> 2)."""
    mantissa = re.split(r"[eE]", token.lstrip("-"))[0].replace(".", "").lstrip("0")
    return len(mantissa.rstrip("0")) or 1


def test_random_doubles_of_every_magnitude_read_back_bit_for_bit_and_shortest(rng):
    bits = rng.integers(0, 2**64, size=20000, dtype=np.uint64)
    values = bits.view(np.float64)
    values = values[np.isfinite(values)]
    extremes = np.array(
        [
            0.0,
            -0.0,
            5e-324,
            -5e-324,
            2.2250738585072014e-308,
            1.7976931348623157e308,
            0.1,
            1 / 3,
            1e22,
            1e23,
            9007199254740993.0,
            123456789.0,
            1e-5,
            0.3,
        ]
    )
    data = np.concatenate([values, extremes])
    data = data[: data.size // 4 * 4].reshape(-1, 4)
    text = csv_bytes(["a", "b", "c", "d"], data).decode()
    lines = text.split("\n")
    assert lines[0] == "a,b,c,d" and lines[-1] == "" and len(lines) == data.shape[0] + 2
    tokens = [line.split(",") for line in lines[1:-1]]
    back = np.array([[float(t) for t in row] for row in tokens])
    assert back.tobytes() == data.tobytes()  # bit for bit, signs of zero included
    for row, values_row in zip(tokens, data):
        for token, value in zip(row, values_row):
            assert digits(token) == digits(repr(float(value))), (token, repr(float(value)))  # Python's repr is shortest
    loaded = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    assert loaded.tobytes() == data.tobytes()


def test_nan_is_an_empty_cell_and_inf_reads_back():
    data = np.array([[1.0, math.nan, math.inf, -math.inf]])
    assert csv_bytes(["t", "V", "x", "y"], data) == b"t,V,x,y\n1,,inf,-inf\n"
    assert [float(v) for v in "1,,inf,-inf".split(",")[2:]] == [math.inf, -math.inf]


def test_same_table_same_bytes_and_empty_table_is_the_header():
    data = np.arange(12.0).reshape(4, 3) / 7
    assert csv_bytes(["a", "b", "c"], data) == csv_bytes(["a", "b", "c"], data.copy())
    assert csv_bytes(["a", "b"], np.zeros((0, 2))) == b"a,b\n"


@pytest.mark.parametrize("name", ["a,b", 'say "x"', "two\nlines"])
def test_a_name_that_would_need_quoting_is_refused(name):
    with pytest.raises(ValueError, match="would need quoting"):
        csv_bytes(["t", name], np.zeros((1, 2)))


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match=r"data must have shape \(rows, 3\), got \(2, 2\)"):
        csv_bytes(["a", "b", "c"], np.zeros((2, 2)))


def test_a_run_csv_holds_the_logged_arrays_bit_for_bit(tmp_path, get_robot):
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "lesson.yaml"
    outcome = prepare(load_scenario(scenario, ["simulation.duration=2.0"])).execute()
    result = outcome.main
    path = tmp_path / "trajectory.csv"
    result.to_csv(path)
    header, data = result.columns()
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == header
    back = np.array([[float(v) if v else math.nan for v in line.split(",")] for line in lines[1:]])
    assert back.shape == data.shape
    assert np.array_equal(back, data, equal_nan=True)
    assert back[~np.isnan(back)].tobytes() == data[~np.isnan(data)].tobytes()


def test_streamed_file_equals_the_encoded_bytes_across_chunks(tmp_path, monkeypatch):
    """write_table_file (a chunk of rows at a time) writes exactly csv_bytes's bytes."""
    import adaptrack.io.tables as table_format
    from adaptrack.io.tables import csv_bytes, decimation, write_table_file

    monkeypatch.setattr(table_format, "CHUNK_ROWS", 97)  # many chunks, the last one short
    rng = np.random.default_rng(7)
    data = rng.standard_normal((1000, 5)) * 10.0 ** rng.integers(-20, 20, (1000, 5))
    data[::13, 2] = np.nan
    data[4, 1], data[5, 0] = np.inf, -0.0
    header = ["time", "q_a", "dq_a", "tau_a", "V"]
    path = tmp_path / "t.csv"
    write_table_file(path, header, data, "csv")
    assert path.read_bytes() == csv_bytes(header, data)
    rows = decimation(len(data), 7)
    write_table_file(path, header, data, "csv", rows=rows)
    assert path.read_bytes() == csv_bytes(header, data[rows])
