"""Caches under faults (issue 15, item 4): nothing is loaded unverified, nothing ends in a traceback.

The native bridge's cache: a truncated library, a foreign ELF, a folder others can write; each
is refused or fails to load, the run goes on on the numba engine with one warning line, and
``adaptrack native`` says why. Numba's cache of the compiled kernels: truncated cache files make
the compiled engines unusable for the process with one warning line; the run goes on on the
reference engine with the same results to rounding.
"""

from __future__ import annotations

import _ctypes
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import native_bridge_or_skip

from adaptrack.engines import native

ROOT = Path(__file__).resolve().parents[2]


def _adaptrack(*args, env, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "adaptrack", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **env},
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def built():
    return native_bridge_or_skip().path


def _cache_with(tmp_path, monkeypatch, library_bytes: bytes, digest_of: bytes) -> dict:
    """A cache folder for this installation's key holding ``library_bytes``, with the sha256 of ``digest_of``."""
    import hashlib

    cache = tmp_path / "cache"
    monkeypatch.setenv("ADAPTRACK_CACHE", str(cache))
    target = native.library_path()
    target.parent.mkdir(parents=True, mode=0o755)
    target.write_bytes(library_bytes)
    target.chmod(0o755)
    native.digest_path(target).write_text(f"{hashlib.sha256(digest_of).hexdigest()}  {target.name}\n")
    return {"ADAPTRACK_CACHE": str(cache)}


def _run_falls_back(tmp_path, env, reason):
    done = _adaptrack(
        "run",
        "scenarios/two_link.yaml",
        "--set",
        "simulation.duration=0.2",
        "--no-plots",
        "--out",
        str(tmp_path / "out"),
        env=env,
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    warnings_ = [line for line in done.stderr.splitlines() if "warning" in line]
    assert len(warnings_) == 1 and warnings_[0].startswith("adaptrack: warning: native loop not used: ")
    assert reason in warnings_[0]
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["complete"] is True
    status = _adaptrack("native", env=env)
    assert status.returncode == 0 and "built: True" in status.stdout
    return status.stdout


def test_truncated_library_is_refused_before_loading(built, tmp_path, monkeypatch):
    whole = built.read_bytes()
    env = _cache_with(tmp_path, monkeypatch, whole[: len(whole) // 3], whole)
    status = _run_falls_back(tmp_path, env, "does not match its recorded sha256")
    assert "verified: False" in status and "not_loaded:" in status and "sha256" in status


def test_foreign_elf_with_a_matching_digest_fails_to_load_and_falls_back(built, tmp_path, monkeypatch):
    foreign = Path(_ctypes.__file__).read_bytes()  # a real shared library (CPython's), not the bridge
    env = _cache_with(tmp_path, monkeypatch, foreign, foreign)
    _run_falls_back(tmp_path, env, "did not load as the native bridge")


def test_cache_folder_writable_by_others_is_refused(built, tmp_path, monkeypatch):
    whole = built.read_bytes()
    env = _cache_with(tmp_path, monkeypatch, whole, whole)
    native.library_path().parent.chmod(0o777)
    status = _run_falls_back(tmp_path, env, "is writable by group or others")
    assert "verified: False" in status


def test_library_without_a_recorded_digest_is_not_loaded(built, tmp_path, monkeypatch):
    whole = built.read_bytes()
    env = _cache_with(tmp_path, monkeypatch, whole, whole)
    native.digest_path(native.library_path()).unlink()
    _run_falls_back(tmp_path, env, "has no recorded sha256")


def test_verified_library_loads(built, tmp_path, monkeypatch):
    whole = built.read_bytes()
    env = _cache_with(tmp_path, monkeypatch, whole, whole)
    code = (
        "from adaptrack.scenario.runner import prepare; from adaptrack.scenario.files import load_scenario\n"
        "s = prepare(load_scenario('scenarios/two_link.yaml', ['compare=[]', 'simulation.duration=0.1']))"
        ".simulations[0]\ns.run(); print(s.last_plan.engine)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env={**os.environ, **env}, timeout=600
    )
    assert done.returncode == 0 and done.stdout.split() == ["native"] and done.stderr == "", done.stderr


def test_truncated_numba_cache_falls_back_to_the_reference_engine(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "ADAPTRACK_NATIVE": "off"}
    args = ("run", "scenarios/lesson.yaml", "--no-plots", "--set", "simulation.duration=2.0")
    first = _adaptrack(*args, "--out", str(tmp_path / "a"), env=env)  # fills the cache
    assert first.returncode == 0, first.stderr
    files = [p for p in (tmp_path / "numba").rglob("*") if p.suffix in (".nbi", ".nbc")]
    assert files
    for path in files:
        data = path.read_bytes()
        path.write_bytes(data[: max(1, len(data) // 2)])
    second = _adaptrack(*args, "--out", str(tmp_path / "b"), env=env)
    assert second.returncode == 0, second.stderr
    assert "Traceback" not in second.stderr
    lines = [line for line in second.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("adaptrack: warning: compiled engines not used: Numba's cache")
    a = json.loads((tmp_path / "a" / "summary.json").read_text())["controllers"]["slotine_li"]["rmse"]
    b = json.loads((tmp_path / "b" / "summary.json").read_text())["controllers"]["slotine_li"]["rmse"]
    assert abs(a - b) <= 1e-12 * a  # the reference engine: the same run to rounding
    shutil.rmtree(tmp_path / "numba")


def test_unusable_numba_cache_folder_still_runs(tmp_path):
    # A cache folder that cannot be created (under a regular file: root cannot write there
    # either, unlike a read-only folder): Numba keeps the kernels in memory, the run completes.
    blocker = tmp_path / "file"
    blocker.write_text("")
    env = {"NUMBA_CACHE_DIR": str(blocker / "numba"), "ADAPTRACK_NATIVE": "off"}
    done = _adaptrack(
        "run",
        "scenarios/lesson.yaml",
        "--no-plots",
        "--set",
        "simulation.duration=1.0",
        "--out",
        str(tmp_path / "out"),
        env=env,
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["complete"] is True
