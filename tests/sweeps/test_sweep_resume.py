"""Sweeps under interruption: per-run appends, ``--resume`` after SIGINT, ``--strict``.

A real local Dask cluster (one worker process) runs short two-link variants. The sweep is
interrupted with SIGINT once two rows are on disk: the table must then be consistent (a header
and whole rows only) and ``sweep.json`` incomplete; ``--resume`` keeps those rows byte for
byte, runs the others, and every new row equals the same variant run on its own.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from adaptrack.cli.main import main  # noqa: E402
from adaptrack.sweeps.sweep import expand, load_sweep, run_one  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TWO_LINK = ROOT / "scenarios" / "two_link.yaml"

SWEEP = f"""
name: resumable
base: {TWO_LINK}
set:
  simulation.duration: 2.0
  compare: []
  outputs.diagnostics: false
grid:
  controller.adaptation.gamma: [0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25]
"""


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _rows(path: Path) -> list[list[str]]:
    text = path.read_text()
    assert text.endswith("\n"), "a row was cut short"
    return list(csv.reader(text.splitlines()))


def test_sigint_leaves_a_consistent_table_and_resume_finishes_it(tmp_path: Path, capsys):
    sweep_path = tmp_path / "resumable.yaml"
    sweep_path.write_text(SWEEP)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "adaptrack",
            "sweep",
            str(sweep_path),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
            "--no-plots",
        ],
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    table = out / "results.csv"
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None:
        if table.exists() and len(table.read_text().splitlines()) >= 3:  # header + two runs
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    # Dask's workers may log the scheduler going away; adaptrack itself reports one line.
    assert "adaptrack: interrupted (SIGINT)" in stderr and "internal error" not in stderr, stderr
    assert "adaptrack/" not in "".join(line for line in stderr.splitlines() if line.startswith("  File")), stderr
    rows = _rows(table)
    header, kept = rows[0], rows[1:]
    assert 2 <= len(kept) < 8
    assert all(len(r) == len(header) for r in kept)
    assert json.loads((out / "sweep.json").read_text())["complete"] is False
    kept_text = {r[0]: r for r in kept}

    code = main(["sweep", str(sweep_path), "--out", str(out), "--workers", "1", "--quiet", "--no-plots", "--resume"])
    assert code == 0, capsys.readouterr().err
    final = _rows(table)
    assert final[0] == header
    assert [r[0] for r in final[1:]] == [str(i) for i in range(8)]
    for row in final[1:]:
        if row[0] in kept_text:
            assert row == kept_text[row[0]], "a finished run was changed by --resume"
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["complete"] is True and meta["resumed"] == len(kept)
    assert meta["status"] == {"ok": 8}
    # A row run after the resume is the variant run on its own, to the last bit.
    new = next(r for r in final[1:] if r[0] not in kept_text)
    runs = expand(load_sweep(sweep_path).sweep)
    alone = run_one(str(TWO_LINK), runs[int(new[0])].overrides)
    rmse = header.index("slotine_li.rmse")
    assert float(new[rmse]) == alone["slotine_li.rmse"]


def test_resume_refuses_a_folder_of_another_sweep(tmp_path: Path, capsys):
    first = tmp_path / "a.yaml"
    first.write_text(SWEEP.replace("[0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25]", "[0.5]"))
    other = tmp_path / "b.yaml"
    other.write_text(SWEEP.replace("[0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25]", "[0.6]"))
    out = tmp_path / "out"
    assert main(["sweep", str(first), "--out", str(out), "--workers", "1", "--quiet", "--no-plots"]) == 0
    before = (out / "results.csv").read_bytes()
    capsys.readouterr()
    code = main(["sweep", str(other), "--out", str(out), "--workers", "1", "--quiet", "--no-plots", "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and "holds a different sweep" in err and err.count("\n") == 1
    assert (out / "results.csv").read_bytes() == before


def test_strict_exits_3_when_a_run_diverged(tmp_path: Path, capsys):
    path = tmp_path / "strict.yaml"
    path.write_text(
        SWEEP.replace("[0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25]", "[1.0, 1.0e12]").replace(
            "simulation.duration: 2.0", "simulation.duration: 0.5"
        )
    )
    args = ["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1", "--quiet", "--no-plots"]
    assert main(args) == 0  # without --strict a diverged run is reported, not an error
    capsys.readouterr()
    assert main([*args, "--strict"]) == 3
    err = capsys.readouterr().err
    assert "--strict: 1 of 2 runs did not finish ok" in err
