"""Promise: a native build is a child that dies with its parent and leaves nothing half-made.

The real build (``adaptrack native --build``, and a first ``adaptrack run``, which builds it) is
started into an empty cache folder and signalled once the compiler proper (``cc1plus``, a
grandchild of the supervisor) runs: SIGTERM, SIGINT and SIGHUP end it with 128 + the signal and
one line; SIGKILL of the parent is answered by the kernel (``PR_SET_PDEATHSIG``). Afterwards no
process of the build runs (a zombie left to a PID 1 that does not reap is not running), and the
cache folder holds neither a partial library nor a ``build.running`` marker. What a build killed
beyond any cleanup leaves (a partial file, a marker naming a dead process) is removed by the
next build, under the folder's lock. Each case costs about a second of compiling.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from adaptrack.engines import native

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def compiler():
    try:
        native.toolchain(check=True)
    except native.NativeUnavailable as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no toolchain here: {exc}")


def _env(cache: Path, **extra) -> dict:
    env = dict(os.environ, ADAPTRACK_CACHE=str(cache), PYTHONUNBUFFERED="1", **extra)
    env["PYTHONPATH"] = str(ROOT / "src") + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _processes() -> dict[int, tuple[int, str, str]]:
    """``{pid: (ppid, name, state)}`` of every process (from /proc)."""
    table = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            text = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        name = text[text.index("(") + 1 : text.rindex(")")]
        state, ppid = text[text.rindex(")") + 2 :].split()[:2]
        table[int(entry)] = (int(ppid), name, state)
    return table


def _descendants(root: int) -> dict[int, str]:
    table = _processes()
    out, todo = {}, [root]
    while todo:
        parent = todo.pop()
        for pid, (ppid, name, _) in table.items():
            if ppid == parent and pid not in out:
                out[pid] = name
                todo.append(pid)
    return out


def _running(pids) -> list[int]:
    table = _processes()
    return [pid for pid in pids if pid in table and table[pid][2] not in ("Z", "X")]


def _signalled_build(args: list[str], env: dict, signum: int) -> tuple[subprocess.Popen, dict[int, str], str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "adaptrack", *args],
        cwd=ROOT,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 300
    family: dict[int, str] = {}
    while time.monotonic() < deadline and proc.poll() is None:
        family = _descendants(proc.pid)
        if "cc1plus" in family.values() or "clang" in family.values():
            break
        time.sleep(0.02)
    assert proc.poll() is None and family, "the build did not start its compiler"
    time.sleep(0.3)
    family.update(_descendants(proc.pid))
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=60)
    return proc, family, stderr


def _leftovers(cache: Path) -> list[str]:
    return sorted(p.name for p in cache.rglob("*") if p.is_file() and p.name != "build.lock")


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_signal_during_native_build_stops_the_compiler_and_leaves_nothing(compiler, tmp_path, signum):
    cache = tmp_path / "cache"
    started = time.monotonic()
    proc, family, stderr = _signalled_build(["native", "--build"], _env(cache), signum)
    assert proc.returncode == 128 + signum, stderr
    lines = stderr.strip().splitlines()
    assert lines[-1] == f"adaptrack: interrupted ({signal.Signals(signum).name})", stderr
    assert all(line.startswith(f"adaptrack: {native.BUILD_NOTICE}") for line in lines[:-1]), stderr  # progress
    assert _running(family) == [], {pid: family[pid] for pid in _running(family)}
    assert _leftovers(cache) == []
    assert time.monotonic() - started < 120  # (the whole build takes about a minute of CPU)


def test_sigterm_during_a_build_for_a_run_stops_it(compiler, tmp_path):
    """A first ``adaptrack run`` builds the native engine: the build may run on a simulation's thread."""
    cache = tmp_path / "cache"
    args = ["run", "scenarios/two_link.yaml", "--no-plots", "--quiet", "--out", str(tmp_path / "out")]
    proc, family, stderr = _signalled_build(args, _env(cache), signal.SIGTERM)
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert "adaptrack: interrupted (SIGTERM)" in stderr and "Traceback" not in stderr, stderr
    assert _running(family) == []
    assert _leftovers(cache) == []
    assert not (tmp_path / "out").exists()


def test_sigkill_of_the_builder_kills_the_compiler_and_cleans_up(compiler, tmp_path):
    cache = tmp_path / "cache"
    proc, family, _ = _signalled_build(["native", "--build"], _env(cache), signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 10
    while _running(family) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _running(family) == [], {pid: family[pid] for pid in _running(family)}
    while _leftovers(cache) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _leftovers(cache) == []


def test_the_next_build_removes_what_a_dead_build_left(compiler, tmp_path):
    """Leftovers beyond any cleanup (the machine stopped): removed under the lock by the next build."""
    try:
        built = native.bridge(wait=True).path
    except native.NativeUnavailable as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no native bridge here: {exc}")
    cache = tmp_path / "cache"
    env = _env(cache)
    folder = cache / built.parent.name
    folder.mkdir(parents=True, mode=0o755)
    shutil.copy(built, folder / built.name)
    shutil.copy(native.digest_path(built), native.digest_path(folder / built.name))
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (folder / "build.running").write_text(json.dumps({"pid": dead.pid, "started": time.time()}))
    (folder / "partial-abc123.so").write_bytes(b"\x7fELF half")
    (folder / "tmpq1w2e3.so").write_bytes(b"")  # (the name of a partial library before this fix)
    status = subprocess.run(
        [sys.executable, "-m", "adaptrack", "native"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120
    )
    assert "build_running" not in status.stdout  # a marker of a dead process is not a running build
    done = subprocess.run(
        [sys.executable, "-m", "adaptrack", "native", "--build"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0 and done.stdout.startswith("already built"), done.stderr
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["adaptrack_native.so", "adaptrack_native.so.sha256", "build.lock"]
    )
