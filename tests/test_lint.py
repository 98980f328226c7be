"""The lint and type checks of pyproject.toml on the tree: ``ruff check``, ``ruff format --check``, ``mypy``.

Each runs only when its tool is installed (both are in the ``test`` extra) and fails with the
tool's own report. Each is also run on a file with a known fault, to show that the check as
configured here does report one (a check that cannot fail proves nothing).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = ROOT / "pyproject.toml"


def _tool(name: str) -> list[str]:
    if importlib.util.find_spec(name) is None:
        pytest.skip(f"{name} is not installed (it is in the 'test' extra)")
    return [sys.executable, "-m", name]


def _run(command: list[str], timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def test_ruff_check_is_clean():
    done = _run([*_tool("ruff"), "check", "--no-cache", "src", "tests", "benchmarks", "examples", "docs"], timeout=300)
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-2000:]


def test_ruff_format_is_clean():
    done = _run(
        [*_tool("ruff"), "format", "--check", "--no-cache", "src", "tests", "benchmarks", "examples", "docs"],
        timeout=300,
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]


def test_ruff_reports_a_fault(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text('"""A module."""\n\nimport os\n\n\ndef f(x):\n    """Uses ``x``."""\n    return x == None\n')
    done = _run([*_tool("ruff"), "check", "--no-cache", "--config", str(PYPROJECT), str(bad)], timeout=120)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "F401" in done.stdout and "E711" in done.stdout, done.stdout


@pytest.mark.slow  # a first run (no cache) takes ~65 s of wall time here (17 s of CPU, load 9.6)
def test_mypy_is_clean():
    done = _run([*_tool("mypy"), "--config-file", str(PYPROJECT), "src/adaptrack"], timeout=900)
    assert done.returncode == 0, done.stdout[-6000:] + done.stderr[-2000:]
    assert "Success: no issues found" in done.stdout, done.stdout[-2000:]


def test_mypy_reports_a_fault(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def half(x: int) -> int:\n    return x / 2\n\n\nlabel: str = half(3)\n")
    done = _run(
        [*_tool("mypy"), "--config-file", str(PYPROJECT), "--cache-dir", str(tmp_path / "cache"), str(bad)], timeout=300
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert "[return-value]" in done.stdout and "[assignment]" in done.stdout, done.stdout
