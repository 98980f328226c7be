"""Faults: signals during a rerun, a full disk, a read-only folder, the viewer under signals.

Every test here runs the real command line in a subprocess (``python -m adaptrack``) and
looks at the file system afterwards. The promises checked:

* a run's folder is one transaction: after SIGINT / SIGTERM / SIGHUP at any point of a rerun
  into a folder holding an earlier run, the folder holds exactly the earlier run (every byte)
  or exactly the new one (the files its manifest lists, with those sizes and hashes, and
  nothing else); no staging folder is left behind;
* a file system without room, or read-only, is refused before the simulation (exit 2, one
  line) or, when it fills up during writing, leaves the earlier run untouched;
* the meshcat server dies with its run on SIGTERM, SIGINT, SIGHUP, SIGKILL and normal exit:
  no process and no listener remain.

Mounting a small tmpfs needs root (as in CI); without it those tests skip and say why.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LESSON = ROOT / "scenarios" / "lesson.yaml"


def _env() -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    src = str(ROOT / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _start(*args, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "adaptrack", *map(str, args)],
        cwd=cwd,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )


def _run(*args, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "adaptrack", *map(str, args)],
        cwd=cwd,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def _digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


def _leftovers(parent: Path) -> list[str]:
    return [p.name for p in parent.iterdir() if ".staging-" in p.name or ".old-" in p.name]


def _is_complete_new_run(folder: Path, duration: float) -> bool:
    """The folder holds exactly one run's files, as its manifest lists them, of ``duration``."""
    summary = json.loads((folder / "summary.json").read_text())
    manifest = summary["manifest"]
    files = {p.name for p in folder.iterdir()}
    assert files == set(manifest) | {"summary.json"}, f"files {sorted(files)} vs manifest {sorted(manifest)}"
    for name, entry in manifest.items():
        data = (folder / name).read_bytes()
        assert len(data) == entry["bytes"] and hashlib.sha256(data).hexdigest() == entry["sha256"], name
    return summary["simulation"]["duration"] == duration


@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """A finished lesson run with plots and the lesson CSV: the folder every rerun targets."""
    base = tmp_path_factory.mktemp("earlier")
    done = _run("run", LESSON, "--out", base / "out", "--quiet", cwd=base)
    assert done.returncode == 0, done.stderr
    return base / "out", _digests(base / "out")


def _wait_for(predicate, proc: subprocess.Popen, timeout: float = 120.0) -> bool:
    """Poll ``predicate`` every millisecond until it holds (True) or the process ends (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.001)
    raise AssertionError("timed out")


def _staging(parent: Path) -> Path | None:
    found = [p for p in parent.iterdir() if p.name.startswith(".out.staging-")]
    return found[0] if found else None


POINTS = {
    # The staging folder exists: the output checks passed, the simulation is about to start.
    "staging-created": lambda parent: _staging(parent) is not None,
    # The first output file is being written into the staging folder.
    "writing": lambda parent: (s := _staging(parent)) is not None and any(True for _ in s.iterdir()),
    # summary.json (written last) is in the staging folder: the swap is imminent.
    "summary-written": lambda parent: (s := _staging(parent)) is not None and (s / "summary.json").exists(),
}


@pytest.mark.parametrize(
    "point, signum",
    [
        ("staging-created", signal.SIGINT),
        ("staging-created", signal.SIGTERM),
        ("simulating", signal.SIGINT),
        ("simulating", signal.SIGTERM),
        ("simulating", signal.SIGHUP),
        ("writing", signal.SIGINT),
        ("writing", signal.SIGTERM),
        ("summary-written", signal.SIGTERM),
    ],
)
def test_signal_during_a_rerun_leaves_the_earlier_run_or_the_whole_new_one(earlier_run, tmp_path, point, signum):
    source, original = earlier_run
    parent = tmp_path / "runs"
    parent.mkdir()
    out = parent / "out"
    shutil.copytree(source, out)
    assert _digests(out) == original
    # The rerun writes fewer files (no plots, no lesson CSV) with other numbers: a mix would show.
    proc = _start(
        "run",
        LESSON,
        "--out",
        out,
        "--quiet",
        "--no-plots",
        "--set",
        "outputs.lesson_csv=false",
        "--set",
        "simulation.duration=12",
        cwd=tmp_path,
    )
    if point == "simulating":
        reached = _wait_for(lambda: POINTS["staging-created"](parent), proc)
        time.sleep(0.2)
    else:
        reached = _wait_for(lambda: POINTS[point](parent), proc)
    if reached and proc.poll() is None:
        proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=300)
    assert "Traceback" not in stderr, stderr
    assert proc.returncode in (0, 128 + signum), (proc.returncode, stderr)
    assert _leftovers(parent) == [], _leftovers(parent)
    if _digests(out) == original:
        outcome = "earlier"
        assert proc.returncode == 128 + signum and f"interrupted ({signal.Signals(signum).name})" in stderr
    else:
        assert _is_complete_new_run(out, 12.0)
        outcome = "new"
    if point == "staging-created" and reached:
        assert outcome == "earlier"  # the signal came before the simulation even began


def test_a_full_file_system_is_refused_before_the_simulation(tmp_path, small_tmpfs):
    mount = small_tmpfs(2)
    done = _run("run", LESSON, "--out", mount / "out", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "free on its file system" in lines[0] and "nothing was written" in lines[0], lines
    assert "Tracking RMSE" not in done.stdout  # not simulated
    assert list(mount.iterdir()) == []


def test_disk_full_while_writing_leaves_the_earlier_run(tmp_path, small_tmpfs):
    """The file system fills up between the checks and the writing (another process wrote)."""
    from adaptrack.errors import OutputError
    from adaptrack.outputs.run_outputs import open_run_folder, write_outputs
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    mount = small_tmpfs(40)
    out = mount / "out"
    earlier = _run("run", LESSON, "--out", out, "--no-plots", "--quiet", "--set", "simulation.duration=5", cwd=tmp_path)
    assert earlier.returncode == 0, earlier.stderr
    original = _digests(out)
    prepared = prepare(load_scenario(LESSON), out)
    folder = open_run_folder(prepared, plots=False)  # the checks pass: there is room now
    outcome = prepared.execute()
    filler = mount / "filler"
    with open(filler, "wb") as handle:  # another writer takes every free byte
        try:
            while True:
                handle.write(b"\0" * (1 << 20))
                handle.flush()
        except OSError:
            pass
    try:
        with pytest.raises(OutputError, match="No space left on device.*left as it was"):
            write_outputs(outcome, plots=False, folder=folder)
    finally:
        filler.unlink()
    assert _digests(out) == original
    assert _leftovers(mount) == []


def test_a_read_only_folder_is_refused_before_the_simulation(tmp_path, small_tmpfs):
    mount = small_tmpfs(40)
    earlier = _run(
        "run", LESSON, "--out", mount / "out", "--no-plots", "--quiet", "--set", "simulation.duration=2", cwd=tmp_path
    )
    assert earlier.returncode == 0, earlier.stderr
    original = _digests(mount / "out")
    subprocess.run(["mount", "-o", "remount,ro", str(mount)], check=True)
    for target in (mount / "out", mount / "new"):
        done = _run("run", LESSON, "--out", target, cwd=tmp_path)
        assert done.returncode == 2, done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "Read-only file system" in lines[0], lines
        assert "Tracking RMSE" not in done.stdout
    assert _digests(mount / "out") == original
    assert sorted(p.name for p in mount.iterdir()) == ["out"]


@pytest.fixture
def small_tmpfs(tmp_path):
    """``small_tmpfs(mib)``: a fresh tmpfs of that size (root only), unmounted afterwards."""
    mounts = []

    def make(mib: int) -> Path:
        point = tmp_path / f"tmpfs{len(mounts)}"
        point.mkdir()
        done = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={mib}m", "tmpfs", str(point)], capture_output=True, text=True
        )
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs (needs root): {done.stderr.strip()}")
        mounts.append(point)
        return point

    yield make
    for point in reversed(mounts):
        subprocess.run(["umount", "-l", str(point)], check=False)


# ----------------------------------------------------------------------------------------------
# the viewer
# ----------------------------------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def _listening(port: int) -> bool:
    with socket.socket() as sock:
        sock.settimeout(1.0)
        return sock.connect_ex(("127.0.0.1", port)) == 0


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "SIGHUP", "SIGKILL", "normal-exit"])
def test_the_viewer_dies_with_its_run(tmp_path, how):
    timeout = "2" if how == "normal-exit" else "300"
    proc = _start(
        "run",
        LESSON,
        "--out",
        tmp_path / "out",
        "--no-plots",
        "--quiet",
        "--set",
        "simulation.duration=2",
        "--viz",
        "--no-browser",
        "--viz-timeout",
        timeout,
        cwd=tmp_path,
    )
    port = None
    deadline = time.monotonic() + 240
    while port is None and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        match = re.search(r"meshcat viewer: http://127\.0\.0\.1:(\d+)/", line)
        if match:
            port = int(match.group(1))
    assert port is not None, proc.stderr.read() if proc.poll() is not None else "no viewer URL"
    servers = [
        pid for pid in _children(proc.pid) if b"adaptrack.viz._bridge" in Path(f"/proc/{pid}/cmdline").read_bytes()
    ]
    assert len(servers) == 1 and _listening(port)
    if how != "normal-exit":
        proc.send_signal(getattr(signal, how))
    proc.communicate(timeout=120)
    # Ctrl-C while the viewer waits closes it (exit 0; 130 while the animation is being
    # loaded); SIGTERM / SIGHUP end the run.
    expected = {"SIGKILL": (-9,), "normal-exit": (0,), "SIGINT": (0, 130)}.get(how, (128 + getattr(signal, how, 0),))
    assert proc.returncode in expected
    deadline = time.monotonic() + 10  # SIGKILL: the kernel's parent-death signal takes a moment
    while time.monotonic() < deadline and (_alive(servers[0]) or _listening(port)):
        time.sleep(0.05)
    assert not _alive(servers[0]), "the meshcat server outlived its run"
    assert not _listening(port), f"something still listens on {port}"


# ----------------------------------------------------------------------------------------------
# the plot workers
# ----------------------------------------------------------------------------------------------


def _descendants(pid: int) -> list[int]:
    found, frontier = [], [pid]
    while frontier:
        children = [c for p in frontier for c in _children(p)]
        found += children
        frontier = children
    return found


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "SIGHUP", "SIGKILL"])
def test_a_signal_while_the_figures_are_drawn_leaves_no_process_behind(earlier_run, tmp_path, how):
    """The figures are drawn by forked workers while the run writes its tables: a signal then ends
    the run (its folder unchanged) and every worker with it."""
    from adaptrack.outputs.workers import usable_cores

    if usable_cores() < 2:
        pytest.skip("one core: the figures are drawn in the run's own process")
    source, original = earlier_run
    parent = tmp_path / "runs"
    parent.mkdir()
    out = parent / "out"
    shutil.copytree(source, out)
    # Panda's seven figures take seconds to draw: the tables are written meanwhile.
    proc = _start(
        "run",
        "panda_payload",
        "--out",
        out,
        "--quiet",
        "--plots",
        "--no-report",
        "--set",
        "simulation.duration=3",
        cwd=tmp_path,
    )
    workers: list[int] = []

    def drawing() -> bool:
        staging = _staging(parent)
        if staging is None or not (staging / "trajectory.csv").exists():
            return False
        workers[:] = _descendants(proc.pid)
        return len(workers) >= 2 and not (staging / "tracking.png").exists()

    reached = _wait_for(drawing, proc)
    assert reached, proc.communicate()[1]
    proc.send_signal(getattr(signal, how))
    stdout, stderr = proc.communicate(timeout=120)
    assert "Traceback" not in stderr, stderr
    signum = getattr(signal, how)
    assert proc.returncode in ((-9,) if how == "SIGKILL" else (128 + signum, 0)), (proc.returncode, stderr)
    deadline = time.monotonic() + 3  # killed by the run on its way out, or by the kernel when it died
    while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
        time.sleep(0.05)
    assert not [pid for pid in workers if _alive(pid)], "a plot worker outlived its run"
    if how != "SIGKILL":
        assert _leftovers(parent) == []
        if proc.returncode != 0:
            assert _digests(out) == original and f"interrupted ({how})" in stderr
