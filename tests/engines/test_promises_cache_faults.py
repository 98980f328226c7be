"""Promise: every cache fault falls back with one line (never a traceback, never "verified: True").

The native bridge's cache (a copy of the real library in a cache folder of this installation's
key): a ``.so.sha256`` that is not text, one cut short; an empty ``.so``
whose digest matches (the sha256 of nothing); each run goes on on the reference engine with one
warning line, and ``adaptrack native`` says ``verified: False`` and why.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest
from test_cache_faults import _cache_with, _run_falls_back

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
