"""Promise: ``adaptrack init`` is one transaction, like a run, and writes only inside its destination.

Each case prepares a destination as the probe did (a file named ``robots`` where the URDF's
folder goes, a destination that is a file, a dangling symbolic link where the scenario goes, a
``robots`` link to a folder outside, a read-only file system, a file system too small for the
second file) and runs ``adaptrack init lesson DEST`` in this process: exit 2, one line naming
the path, no traceback, the destination (and what lies outside it) exactly as it was.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from adaptrack.cli.main import main


def _tree(root: Path) -> dict[str, tuple]:
    out = {}
    for path in sorted(root.rglob("*")):
        info = path.lstat()
        data = path.read_bytes() if path.is_file() and not path.is_symlink() else None
        out[str(path.relative_to(root))] = (info.st_mode, data, os.readlink(path) if path.is_symlink() else None)
    return out


def _init(capsys, *args) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(["init", *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _file_named_robots(work: Path) -> Path:
    (work / "dest").mkdir()
    (work / "dest" / "robots").write_text("not a folder\n")
    return work / "dest"


def _destination_is_a_file(work: Path) -> Path:
    (work / "dest").write_text("a file\n")
    return work / "dest"


def _dangling_link_as_the_scenario(work: Path) -> Path:
    (work / "dest").mkdir()
    os.symlink(work / "outside.yaml", work / "dest" / "my_lesson.yaml")  # writing through it lands outside
    return work / "dest"


def _robots_links_outside(work: Path) -> Path:
    (work / "dest").mkdir()
    (work / "elsewhere").mkdir()
    os.symlink(work / "elsewhere", work / "dest" / "robots")
    return work / "dest"


def _under_a_file(work: Path) -> Path:
    (work / "blocker").write_text("x")
    return work / "blocker" / "dest"


CASES = {
    "file-named-robots": (_file_named_robots, ["robots", "not a folder"]),
    "destination-is-a-file": (_destination_is_a_file, ["dest", "is a regular file, not a folder"]),
    "dangling-link-inside": (_dangling_link_as_the_scenario, ["my_lesson.yaml", "exists already", "symbolic link"]),
    "robots-links-outside": (_robots_links_outside, ["robots", "symbolic link", "only inside the destination"]),
    "destination-under-a-file": (_under_a_file, ["blocker", "not a folder"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_init_refuses_and_writes_nothing(case, tmp_path: Path, capsys):
    make, words = CASES[case]
    work = tmp_path / "work"
    work.mkdir()
    dest = make(work)
    before = _tree(work)
    code, out, err = _init(capsys, "lesson", str(dest))
    assert "Traceback" not in err, err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("adaptrack: error: init: ") and "nothing was written" in err, err
    for word in words:
        assert word in err, (word, err)
    assert _tree(work) == before, "init wrote something"


def _mount(target: Path, options: str) -> None:
    target.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(target)], capture_output=True)
    if done.returncode != 0:
        if os.environ.get("CI"):
            raise AssertionError(done.stderr)
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")


@pytest.fixture
def mounts(tmp_path):
    made: list[Path] = []

    def mount(name: str, options: str) -> Path:
        target = tmp_path / name
        _mount(target, options)
        made.append(target)
        return target

    yield mount
    for target in made:
        subprocess.run(["umount", str(target)], check=True)


def test_init_on_a_read_only_file_system_is_one_line(mounts, capsys):
    """(Root writes into a mode-0555 folder anyway: a read-only mount is read-only for root too.)"""
    dest = mounts("ro", "ro,size=1m")
    code, _, err = _init(capsys, "lesson", str(dest / "copy"))
    assert code == 2 and err.count("\n") == 1 and "Read-only file system" in err and "nothing was written" in err, err
    assert list(dest.iterdir()) == []


def test_init_that_runs_out_of_room_leaves_nothing_half_written(mounts, capsys, tmp_path):
    """No room for the copy: no file is left half-written, nor the folders init created."""
    dest = mounts("small", "size=8k")
    with open(dest / "filler", "wb") as handle:  # leave room for about one small file
        handle.write(b"\0" * (8192 - 4096))
    before = _tree(dest)
    code, _, err = _init(capsys, "lesson", str(dest / "copy"))
    assert code == 2 and err.count("\n") == 1 and "No space left on device" in err, err
    assert _tree(dest) == before


def test_init_writes_the_copy_when_all_is_well(tmp_path: Path, capsys):
    code, out, err = _init(capsys, "lesson", str(tmp_path / "copy"))
    assert code == 0, err
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == [
        "copy",
        "copy/my_lesson.yaml",
        "copy/robots",
        "copy/robots/lesson_link.urdf",
    ]
    code, _, err = main(["check", str(tmp_path / "copy" / "my_lesson.yaml")]), None, None
    assert code == 0
