"""Caches under faults (issue 15, item 4): nothing is loaded unverified, nothing ends in a traceback.

The native bridge's cache: a truncated library, a foreign ELF, a folder others can write; each
is refused or fails to load, the run goes on on the reference engine with one warning line
(the same results to rounding), and ``adaptrack native`` says why.
"""

from __future__ import annotations

import _ctypes
import json
import os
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
    assert len(warnings_) == 1, done.stderr
    assert warnings_[0].startswith("adaptrack: warning: native engine not used, the reference engine runs")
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
