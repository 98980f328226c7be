"""Promise: special files are never replaced; output paths that cannot work are refused first.

``--html``, ``--out`` and every file the toolkit writes atomically (temporary file, then rename
over the path) accept only a regular file or a new path: a rename over a device node would
replace it with a regular file (as root, the system's ``/dev/full``), over a FIFO or a symbolic
link the FIFO or the link. The cases here use a FIFO (``os.mkfifo``) and a symbolic link to
``/dev/null``, and assert afterwards that ``/dev/null`` is still a character device; no test
names a device node directly. ``check`` refuses what ``run`` refuses. ``--out`` on a mount point
(a run replaces its folder as a whole) and a path past the system's limits are refused before
the simulation; a legal 240-character ``name:`` runs (its staging folder's name is cut to fit).
"""

from __future__ import annotations

import os
import stat
import subprocess
from pathlib import Path

import pytest
from test_hostile_inputs import CHECK, RUN, Case, _build, _snapshot, _sub, run_cli

from adaptrack.errors import OutputError
from adaptrack.io.atomic import atomic_write_bytes

DEV_NULL = os.stat("/dev/null")


def _fifo(name: str):
    return lambda d: os.mkfifo(d / name)


def _null_link(name: str):
    return lambda d: os.symlink("/dev/null", d / name)


def _file_link(name: str):
    def make(d):
        (d / "real.html").write_text("kept")
        os.symlink("real.html", d / name)

    return make


CASES = [
    Case(
        "html-fifo-run",
        RUN + ["--html", "page.html"],
        ["--html", "is a FIFO", "regular file"],
        setup=_fifo("page.html"),
    ),
    Case("html-fifo-check", CHECK + ["--html", "page.html"], ["--html", "is a FIFO"], setup=_fifo("page.html")),
    Case(
        "html-link-to-dev-null-run",
        RUN + ["--html", "page.html"],
        ["--html", "character device", "/dev/null"],
        setup=_null_link("page.html"),
    ),
    Case(
        "html-link-to-dev-null-check",
        CHECK + ["--html", "page.html"],
        ["--html", "character device"],
        setup=_null_link("page.html"),
    ),
    Case(
        "html-link-to-a-file",
        RUN + ["--html", "page.html"],
        ["--html", "symbolic link", "real.html"],
        setup=_file_link("page.html"),
    ),
    Case("out-fifo-run", RUN + ["--out", "out"], ["--out", "is a FIFO, not a folder"], setup=_fifo("out")),
    Case("out-fifo-check", CHECK + ["--out", "out"], ["--out", "is a FIFO, not a folder"], setup=_fifo("out")),
    Case(
        "out-link-to-dev-null", RUN + ["--out", "out"], ["is a character device, not a folder"], setup=_null_link("out")
    ),
    Case("out-name-too-long", RUN + ["--out", "x" * 300], ["--out", "300 bytes", "255"]),
    Case("out-path-too-long", CHECK + ["--out", "/".join(["d" * 200] * 25)], ["--out", "the path is", "bytes"]),
    Case("html-name-too-long", CHECK + ["--html", "h" * 300 + ".html"], ["--html", "bytes"]),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_special_file_is_refused_and_left_alone(case: Case, tmp_path: Path, monkeypatch, capsys):
    folder = tmp_path / "work"
    folder.mkdir()
    _build(case, folder)
    monkeypatch.chdir(folder)
    before = _snapshot(folder)
    code, out, err = run_cli(case.args, capsys)
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    assert code == 2, f"exit {code}; stderr: {err}"
    assert len(lines) == 1 and lines[0].startswith("adaptrack: error: "), err
    for word in case.expect:
        assert word in lines[0], f"{word!r} not in: {lines[0]}"
    assert _snapshot(folder) == before, "files were created or changed"
    now = os.stat("/dev/null")
    assert stat.S_ISCHR(now.st_mode) and now.st_rdev == DEV_NULL.st_rdev


def test_every_atomic_write_refuses_a_special_file(tmp_path: Path):
    """The one function every output goes through (tables, plots, summary.json, report.html, sweep files)."""
    os.mkfifo(tmp_path / "fifo")
    os.symlink("/dev/null", tmp_path / "null")
    (tmp_path / "dir").mkdir()
    for name, kind in (("fifo", "a FIFO"), ("null", "character device"), ("dir", "a folder")):
        with pytest.raises(OutputError, match=kind):
            atomic_write_bytes(tmp_path / name, b"x")
    assert stat.S_ISFIFO(os.lstat(tmp_path / "fifo").st_mode)
    assert os.readlink(tmp_path / "null") == "/dev/null"
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir", "fifo", "null"]  # no temporary file left
    atomic_write_bytes(tmp_path / "new", b"x")  # a new path, then a regular file: written
    atomic_write_bytes(tmp_path / "new", b"y")
    assert (tmp_path / "new").read_bytes() == b"y"


def test_a_legal_240_character_name_runs(tmp_path: Path, monkeypatch, capsys):
    name = "n" * 240
    _build(Case("long", RUN, [], scenario=_sub("name: hostile", f"name: {name}")), tmp_path)
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(["run", "scenario.yaml", "--no-plots", "--quiet"], capsys)
    assert code == 0, err
    assert (tmp_path / "out" / name / "summary.json").is_file()
    assert [p.name for p in (tmp_path / "out").iterdir()] == [name]  # no staging folder left


@pytest.fixture
def mount_point(tmp_path):
    mount = tmp_path / "mnt"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        if os.environ.get("CI"):
            raise AssertionError(done.stderr)
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=True)


def test_out_on_a_mount_point_is_refused_before_the_run(mount_point, tmp_path, monkeypatch, capsys):
    _build(Case("mount", RUN, []), tmp_path)
    monkeypatch.chdir(tmp_path)
    for command in (["check", "scenario.yaml"], ["run", "scenario.yaml", "--no-plots", "--quiet"]):
        code, _, err = run_cli([*command, "--out", str(mount_point)], capsys)
        assert code == 2 and err.count("\n") == 1 and "is a mount point" in err, err
        assert list(mount_point.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.urdf", "mnt", "scenario.yaml"]
    code, _, err = run_cli(["run", "scenario.yaml", "--no-plots", "--quiet", "--out", str(mount_point / "run")], capsys)
    assert code == 0, err  # a folder inside it works
    assert (mount_point / "run" / "summary.json").is_file()
