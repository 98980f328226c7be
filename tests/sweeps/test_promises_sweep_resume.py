"""Promise: ``sweep --resume`` refuses a table it cannot prove is this sweep's own, or resumes it exactly.

One real four-run sweep (a local Dask cluster, one worker) is run once; each case copies its
folder, tampers with it as the probe did (``sweep.json`` deleted or ``null``, a fabricated row
for run 99, a row with another run's values, a non-UTF-8 or folder ``results.csv``), and runs
``adaptrack sweep --resume``: exit 2, one line naming the file, the folder byte for byte as it
was. An untampered complete folder resumes exactly (every row kept, nothing run). A full disk
while the table is written (a small tmpfs; root only) leaves the table as it was: whole rows.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from adaptrack.cli.main import main  # noqa: E402
from adaptrack.sweeps.table import TableLog  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TWO_LINK = ROOT / "scenarios" / "two_link.yaml"

SWEEP = f"""
name: resumable
base: {TWO_LINK}
set:
  simulation.duration: 0.2
  compare: []
  outputs.diagnostics: false
grid:
  controller.adaptation.gamma: [0.5, 1.0, 1.5, 2.0]
"""


def _digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(folder.rglob("*"))
    }


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A complete four-run sweep folder (and its sweep file beside it)."""
    base = tmp_path_factory.mktemp("sweep")
    (base / "sweep.yaml").write_text(SWEEP)
    code = main(
        ["sweep", str(base / "sweep.yaml"), "--out", str(base / "out"), "--workers", "1", "--quiet", "--no-plots"]
    )
    assert code == 0
    return base


def _copy(finished: Path, tmp_path: Path) -> tuple[Path, Path]:
    shutil.copy(finished / "sweep.yaml", tmp_path / "sweep.yaml")
    shutil.copytree(finished / "out", tmp_path / "out")
    return tmp_path / "sweep.yaml", tmp_path / "out"


def _append_row(out: Path, run: int, changes: dict | None = None, source: int = 0) -> None:
    """A row copied from run ``source`` with its index set to ``run`` (and ``changes``)."""
    rows = list(csv.reader((out / "results.csv").read_text().splitlines()))
    header, row = rows[0], list(rows[1 + source])
    row[0] = str(run)
    for key, value in (changes or {}).items():
        row[header.index(key)] = value
    with open(out / "results.csv", "a", newline="") as handle:
        csv.writer(handle).writerow(row)


def _replace_row(out: Path, run: int, key: str, value: str) -> None:
    rows = list(csv.reader((out / "results.csv").read_text().splitlines()))
    rows[1 + run][rows[0].index(key)] = value
    with open(out / "results.csv", "w", newline="") as handle:
        csv.writer(handle).writerows(rows)


def _cut_line(out: Path, line: int) -> None:
    """Line ``line`` (0: the header) cut short, its newline kept: no TableLog writes that."""
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    lines[line] = lines[line][:12] + "\n"
    (out / "results.csv").write_text("".join(lines))


TAMPERING = {
    "sweep-json-deleted": (lambda out: (out / "sweep.json").unlink(), ["sweep.json", "nothing proves"]),
    "sweep-json-null": (lambda out: (out / "sweep.json").write_text("null\n"), ["sweep.json", "not a sweep's record"]),
    "sweep-json-not-json": (lambda out: (out / "sweep.json").write_bytes(b"\xff{"), ["sweep.json", "cannot be read"]),
    "fabricated-row-99": (lambda out: _append_row(out, 99), ["results.csv", "run 99", "4 runs"]),
    "row-twice": (lambda out: _append_row(out, 1, source=1), ["results.csv", "run 1 is there twice"]),
    "row-of-another-variant": (
        lambda out: _replace_row(out, 2, "controller.adaptation.gamma", "7.0"),
        ["results.csv", "run 2", "controller.adaptation.gamma=7.0"],
    ),
    "row-cut-in-the-middle": (lambda out: _cut_line(out, 2), ["results.csv", "line 3 has"]),
    "results-not-utf8": (
        lambda out: (out / "results.csv").write_bytes(b"run,\xff\xfe\n"),
        ["results.csv", "cannot be read"],
    ),
    "results-is-a-folder": (
        lambda out: ((out / "results.csv").unlink(), (out / "results.csv").mkdir()),
        ["results.csv", "a folder"],
    ),
    "results-is-a-fifo": (
        lambda out: ((out / "results.csv").unlink(), os.mkfifo(out / "results.csv")),
        ["results.csv", "a FIFO"],
    ),
}


@pytest.mark.parametrize("case", sorted(TAMPERING))
def test_resume_refuses_a_table_it_cannot_prove(finished, tmp_path, capsys, case):
    tamper, words = TAMPERING[case]
    sweep, out = _copy(finished, tmp_path)
    tamper(out)
    before = _digests(out)
    capsys.readouterr()
    code = main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet", "--no-plots", "--resume"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert (
        err.count("\n") == 1
        and err.startswith("adaptrack: error: --resume: ")
        or err.startswith("adaptrack: error: sweep output")
    ), err
    for word in words:
        assert word in err, (word, err)
    assert _digests(out) == before, "the folder was changed"


def test_a_folder_in_the_table_s_place_is_refused_without_resume_too(finished, tmp_path, capsys):
    sweep, out = _copy(finished, tmp_path)
    (out / "results.csv").unlink()
    (out / "results.csv").mkdir()
    before = _digests(out)
    capsys.readouterr()
    code = main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "results.csv: is a folder" in err, err
    assert _digests(out) == before


def test_resume_of_a_complete_sweep_keeps_every_row_exactly(finished, tmp_path, capsys):
    sweep, out = _copy(finished, tmp_path)
    table = (out / "results.csv").read_bytes()
    capsys.readouterr()
    code = main(["sweep", str(sweep), "--out", str(out), "--workers", "1", "--quiet", "--no-plots", "--resume"])
    assert code == 0, capsys.readouterr().err
    assert (out / "results.csv").read_bytes() == table
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["resumed"] == 4 and meta["runs"] == 4 and meta["complete"] is True


@pytest.fixture
def small_tmpfs(tmp_path):
    mount = tmp_path / "mnt"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        if os.environ.get("CI"):
            raise AssertionError(done.stderr)
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=True)


def _fill(folder: Path) -> None:
    """Fill the file system of ``folder`` to the last byte (unbuffered writes, pages then bytes)."""
    fd = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    try:
        for chunk in (b"\0" * 4096, b"\0"):
            try:
                while os.write(fd, chunk) == len(chunk):
                    pass
            except OSError:
                pass
    finally:
        os.close(fd)


def test_a_full_disk_while_a_row_is_appended_leaves_whole_rows(small_tmpfs):
    path = small_tmpfs / "results.csv"
    log = TableLog(path, ["run", "status", "message"], [["0", "ok", ""]])
    before = path.read_bytes()
    try:
        _fill(small_tmpfs)
        with pytest.raises(OSError):
            log.append({"run": 1, "status": "ok", "message": "x" * 8192})
    finally:
        log.close()
    assert path.read_bytes() == before  # not a byte of the row that did not fit


def test_a_full_disk_during_resume_is_one_line_and_the_table_stays(finished, small_tmpfs, capsys, monkeypatch):
    shutil.copy(finished / "sweep.yaml", small_tmpfs.parent / "sweep.yaml")
    out = small_tmpfs / "out"
    shutil.copytree(finished / "out", out)
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:3]))  # interrupted after two runs
    _fill(small_tmpfs)
    before = _digests(out)
    monkeypatch.chdir(small_tmpfs.parent)
    capsys.readouterr()
    code = main(
        [
            "sweep",
            str(small_tmpfs.parent / "sweep.yaml"),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
            "--no-plots",
            "--resume",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "No space left on device" in err and "--resume" in err, err
    assert _digests(out) == before


def test_check_of_a_sweep_refuses_a_fifo_as_its_table(finished, tmp_path, capsys):
    """``adaptrack check SWEEP`` checks the files ``sweep`` would write, as ``check`` does for a run."""
    sweep, out = _copy(finished, tmp_path)
    (out / "results.csv").unlink()
    os.mkfifo(out / "results.csv")
    capsys.readouterr()
    code = main(["check", str(sweep), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "results.csv: is a FIFO" in err, err
    assert main(["check", str(sweep), "--out", str(tmp_path / "new")]) == 0
