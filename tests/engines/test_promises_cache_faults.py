"""Promise: every cache fault falls back with one line (never a traceback, never "verified: True").

The native bridge's cache (a copy of the real library in a cache folder of this installation's
key): a ``.so.sha256`` that is not text, one cut short; an empty ``.so``
whose digest matches (the sha256 of nothing); each run goes on on the ``numba`` engine with one
warning line, and ``adaptrack native`` says ``verified: False`` and why. Numba's cache: a valid
entry of another kernel copied over one (it used to load as that other function and crash with
``TypeError: reference expected 6 arguments``) falls back to the reference engine, with one
warning line and the reference engine's numbers.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest
from test_cache_faults import _adaptrack, _cache_with, _run_falls_back

from adaptrack.engines import native

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def built():
    """The real native library of this installation (built once if it is not)."""
    try:
        return native.bridge(wait=True).path
    except native.NativeUnavailable as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"no native bridge here: {exc}")


def test_a_digest_record_that_is_not_text_falls_back(built, tmp_path, monkeypatch):
    whole = built.read_bytes()
    env = _cache_with(tmp_path, monkeypatch, whole, whole)
    native.digest_path(native.library_path()).write_bytes(b"\xff\xfe\x00 not a digest \x80\n")
    status = _run_falls_back(tmp_path, env, "does not hold a sha256")
    assert "verified: False" in status and "Traceback" not in status


def test_a_digest_record_cut_short_falls_back(built, tmp_path, monkeypatch):
    whole = built.read_bytes()
    env = _cache_with(tmp_path, monkeypatch, whole, whole)
    record = native.digest_path(native.library_path())
    record.write_bytes(record.read_bytes()[:20])
    status = _run_falls_back(tmp_path, env, "does not hold a sha256")
    assert "verified: False" in status


def test_an_empty_library_with_a_matching_digest_is_not_verified(built, tmp_path, monkeypatch):
    env = _cache_with(tmp_path, monkeypatch, b"", b"")  # the record holds sha256(b""): it matches
    assert native.digest_path(native.library_path()).read_text().split()[0] == hashlib.sha256(b"").hexdigest()
    status = _run_falls_back(tmp_path, env, "is empty")
    assert "verified: False" in status and "verified: True" not in status


def test_a_text_file_with_a_matching_digest_is_not_verified(built, tmp_path, monkeypatch):
    text = b"#!/bin/sh\necho not a library\n"
    env = _cache_with(tmp_path, monkeypatch, text, text)
    status = _run_falls_back(tmp_path, env, "is not a shared library")
    assert "verified: False" in status


def test_numba_cache_entry_of_another_kernel_falls_back(tmp_path):
    cache = tmp_path / "numba"
    env = {"NUMBA_CACHE_DIR": str(cache), "ADAPTRACK_NATIVE": "off"}
    fill = ("run", "scenarios/two_link.yaml", "--no-plots", "--set", "simulation.duration=0.1", "--set", "compare=[]")
    assert _adaptrack(*fill, "--out", str(tmp_path / "fill"), env=env).returncode == 0  # several kernels cached
    args = ("run", "scenarios/lesson.yaml", "--no-plots", "--set", "simulation.duration=2.0")
    first = _adaptrack(*args, "--out", str(tmp_path / "a"), env=env)
    assert first.returncode == 0, first.stderr
    data = {p.name: p for p in cache.rglob("*.nbc")}
    target = next(p for name, p in data.items() if name.startswith("_kernels.scalar_rk4-"))
    other = next(p for name, p in data.items() if name.startswith("_kernels.reference-"))
    shutil.copy(other, target)  # a valid entry, of another function
    second = _adaptrack(*args, "--out", str(tmp_path / "b"), env=env)
    assert second.returncode == 0, second.stderr
    assert "Traceback" not in second.stderr
    lines = [line for line in second.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("adaptrack: warning: compiled engines not used: Numba's cache"), (
        lines
    )
    assert "holds the code of reference" in lines[0]
    a = json.loads((tmp_path / "a" / "summary.json").read_text())["controllers"]["slotine_li"]["rmse"]
    b = json.loads((tmp_path / "b" / "summary.json").read_text())["controllers"]["slotine_li"]["rmse"]
    assert abs(a - b) <= 1e-12 * a  # the reference engine: the same run to rounding


def test_foreign_cache_entry_sees_nothing_in_a_sound_process():
    pytest.importorskip("numba")
    from adaptrack.engines.compiled import kernels
    from adaptrack.engines.compiled_runs import foreign_cache_entry

    kernels()
    assert foreign_cache_entry() is None
