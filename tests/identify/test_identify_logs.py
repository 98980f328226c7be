"""Bad logs get one clear line and exit 2; good layouts (column maps, Parquet, jitter) are read."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq
import pytest
from identify_support import analytic_log

from adaptrack.cli.main import main
from adaptrack.identify import ColumnMap, LogError, Processing, identify, read_log
from adaptrack.io.tables import csv_bytes


@pytest.fixture(scope="module")
def good_log(tmp_path_factory):
    """A 6 s noise-free Panda log (with a 2 kg payload) and its truth."""
    return analytic_log(tmp_path_factory.mktemp("logs") / "panda.csv")


def _table(path):
    table = pa_csv.read_csv(path)
    return list(table.column_names), np.column_stack([table.column(c).to_numpy() for c in table.column_names])


def _write(path, header, data):
    path.write_bytes(csv_bytes(header, data))
    return path


def _cli_error(capsys, argv, tmp_path) -> str:
    out = tmp_path / "out"
    code = main(["identify", *map(str, argv), "--out", str(out), "--no-plots"])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("adaptrack: error: "), captured.err
    assert "Traceback" not in captured.err
    assert not out.exists(), "nothing may be written on a bad log"
    assert not any(p.name.startswith(".out.staging") for p in tmp_path.iterdir())
    return lines[0]


def test_missing_column(good_log, tmp_path, capsys):
    header, data = _table(good_log[0])
    k = header.index("tau_panda_joint3")
    log = _write(tmp_path / "missing.csv", header[:k] + header[k + 1 :], np.delete(data, k, axis=1))
    line = _cli_error(capsys, [log, "--robot", "panda"], tmp_path)
    assert f"{log}: column 'tau_panda_joint3' missing" in line and "--columns" in line


def test_misnamed_columns_and_the_map_that_reads_them(good_log, tmp_path, capsys):
    header, data = _table(good_log[0])
    renamed = []
    for name in header:
        for old, new in (("dq_panda_joint", "vel"), ("q_panda_joint", "pos"), ("tau_panda_joint", "effort")):
            if name.startswith(old):
                name = new + name[len(old) :]
        renamed.append("t" if name == "time" else name)
    log = _write(tmp_path / "other.csv", renamed, data)
    line = _cli_error(capsys, [log, "--robot", "panda"], tmp_path)
    assert "column 'time' missing" in line
    mapping = "time=t,q=pos{n},dq=vel{n},tau=effort{n}"
    mapped = identify(log, "panda", columns=mapping, pd_samples=0)
    direct = identify(good_log[0], "panda", pd_samples=0)
    np.testing.assert_array_equal(mapped.ls.phi, direct.ls.phi)
    assert ColumnMap.parse(mapping).column("q", "panda_joint4", 3) == "pos4"


def test_bad_column_map(good_log, tmp_path, capsys):
    line = _cli_error(capsys, [good_log[0], "--robot", "panda", "--columns", "angle=q{n}"], tmp_path)
    assert "unknown key 'angle'" in line and "time, q, dq, tau" in line


def test_nan_rows(good_log, tmp_path, capsys):
    header, data = _table(good_log[0])
    data = data.copy()
    data[100, header.index("q_panda_joint5")] = np.nan
    data[200, header.index("tau_panda_joint1")] = np.nan
    log = _write(tmp_path / "nan.csv", header, data)
    line = _cli_error(capsys, [log, "--robot", "panda"], tmp_path)
    assert "2 row(s) hold NaN" in line and "data row 101" in line and "'q_panda_joint5'" in line


def test_non_monotonic_time(good_log, tmp_path, capsys):
    header, data = _table(good_log[0])
    data = data.copy()
    data[[50, 51], 0] = data[[51, 50], 0]
    log = _write(tmp_path / "time.csv", header, data)
    line = _cli_error(capsys, [log, "--robot", "panda"], tmp_path)
    assert "column 'time' does not increase at data row 52" in line


def test_too_few_samples(good_log, tmp_path, capsys):
    header, data = _table(good_log[0])
    tiny = _write(tmp_path / "tiny.csv", header, data[:12])
    assert "12 samples; at least 20" in _cli_error(capsys, [tiny, "--robot", "panda"], tmp_path)
    short = _write(tmp_path / "short.csv", header, data[:250])
    assert "dropped at each end" in _cli_error(capsys, [short, "--robot", "panda"], tmp_path)
    few = _write(tmp_path / "few.csv", header, data[:80])
    line = _cli_error(capsys, [few, "--robot", "panda", "--cutoff", "0", "--decimate", "10"], tmp_path)
    assert "too few samples" in line and "equations" in line and "base parameters" in line


def test_joints_of_another_robot(good_log, tmp_path, capsys):
    line = _cli_error(capsys, [good_log[0], "--robot", "ur5"], tmp_path)
    assert "do not match ur5's" in line and "shoulder_pan_joint" in line


def test_a_joint_that_never_moves(tmp_path, capsys):
    log, _ = analytic_log(tmp_path / "still.csv", duration=4.0, still=(2,))
    line = _cli_error(capsys, [log, "--robot", "panda"], tmp_path)
    assert "not excited: joint(s) panda_joint3 never move" in line


def test_unexcited_directions_are_named(tmp_path, capsys):
    """A joint whose velocity never changes sign: its Coulomb (sign) and offset columns coincide."""
    log, _ = analytic_log(tmp_path / "ok.csv", duration=4.0)
    header, data = _table(log)
    j = header.index("q_panda_joint1")
    t = data[:, 0]
    data[:, j] = -1.0 + 0.4 * t + 0.05 * np.sin(2 * np.pi * 0.5 * t)
    data[:, header.index("dq_panda_joint1")] = 0.4 + 0.05 * 2 * np.pi * 0.5 * np.cos(2 * np.pi * 0.5 * t)
    bad = _write(tmp_path / "one_way.csv", header, data)
    line = _cli_error(capsys, [bad, "--robot", "panda", "--coulomb-smoothing", "0"], tmp_path)
    assert "not excited" in line and "panda_joint1.offset" in line and "base parameter directions" in line


def test_filter_options_out_of_range(good_log, tmp_path, capsys):
    assert "below the Nyquist frequency 500 Hz" in _cli_error(
        capsys, [good_log[0], "--robot", "panda", "--cutoff", "600"], tmp_path
    )
    assert "aliasing" in _cli_error(capsys, [good_log[0], "--robot", "panda", "--decimate", "50"], tmp_path)
    assert "--order 0" in _cli_error(capsys, [good_log[0], "--robot", "panda", "--order", "0"], tmp_path)
    assert "unknown term 'stiction'" in _cli_error(
        capsys, [good_log[0], "--robot", "panda", "--friction", "viscous,stiction"], tmp_path
    )


def test_unreadable_files(tmp_path, capsys):
    assert "log file not found" in _cli_error(capsys, [tmp_path / "nope.csv", "--robot", "panda"], tmp_path)
    odd = tmp_path / "log.xlsx"
    odd.write_text("x")
    assert "unknown log format '.xlsx'" in _cli_error(capsys, [odd, "--robot", "panda"], tmp_path)
    text = tmp_path / "text.csv"
    text.write_text("time,q_panda_joint1\n0,a\n")
    assert "column 'q_panda_joint1' is not numeric" in _cli_error(capsys, [text, "--robot", "panda"], tmp_path)


def test_parquet_and_differentiated_velocities(good_log, tmp_path):
    header, data = _table(good_log[0])
    keep = [i for i, h in enumerate(header) if not h.startswith("dq_")]
    path = tmp_path / "log.parquet"
    pq.write_table(pa.table({header[i]: data[:, i] for i in keep}), path)
    log = read_log(path, good_log[1]["robot"].joint_names)
    assert log.dq is None and log.q.shape == (data.shape[0], 7)
    a = identify(path, "panda", pd_samples=0, processing=Processing(cutoff=0))
    b = identify(good_log[0], "panda", pd_samples=0, processing=Processing(cutoff=0))
    # dq differentiated (4th order) from q agrees with the logged dq to the differences' error
    assert np.linalg.norm(a.ls.phi - b.ls.phi) <= 1e-6 * np.linalg.norm(b.ls.phi)


def test_jittered_timestamps_are_resampled(good_log, tmp_path):
    header, data = _table(good_log[0])
    rng = np.random.default_rng(1)
    t = data[:, 0] + rng.uniform(-2e-4, 2e-4, size=data.shape[0])
    t[0] = data[0, 0]
    jittered = data.copy()
    for c in range(1, data.shape[1]):  # the signals at the jittered instants
        jittered[:, c] = np.interp(t, data[:, 0], data[:, c])
    jittered[:, 0] = t
    path = _write(tmp_path / "jitter.csv", header, jittered)
    log = read_log(path, good_log[1]["robot"].joint_names)
    assert log.resampled and "resampled linearly" in log.notes[0]
    assert np.allclose(np.diff(log.time), np.median(np.diff(t)), rtol=1e-9)
    result = identify(path, "panda", pd_samples=0)
    assert result.relative_error["least_squares"] < 1e-2


def test_log_error_is_an_adaptrack_error():
    from adaptrack.errors import AdaptrackError

    assert issubclass(LogError, AdaptrackError)


def test_unknown_frame_and_body(good_log, tmp_path, capsys):
    line = _cli_error(capsys, [good_log[0], "--robot", "panda", "--payload-only", "flange"], tmp_path)
    assert "unknown frame (--payload-only) 'flange'" in line and "panda_hand_tcp" in line
    line = _cli_error(capsys, [good_log[0], "--robot", "panda", "--bodies", "panda_link9"], tmp_path)
    assert "unknown body (--bodies) 'panda_link9'" in line
