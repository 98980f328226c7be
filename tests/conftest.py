"""Shared fixtures of the test suite: cached robots, a seeded RNG and a URDF writer.

Kept small and generic on purpose; test modules build their own specific set-ups.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import numpy as np
import pytest

from adaptrack.model.robots import load_robot


@functools.cache
def _cached_robot(name: str):
    return load_robot(name)


@pytest.fixture(scope="session")
def get_robot():
    """``get_robot(name)``: a robot loaded once per session (treat it as read-only)."""
    return _cached_robot


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator, fresh for every test."""
    return np.random.default_rng(20240611)


def _random_configuration(model, rng: np.random.Generator, count: int, default_range: float = np.pi) -> np.ndarray:
    """``count`` joint positions, uniform within the joint limits where they are finite.

    Joints with infinite (or absurdly large) limits are drawn in ``[-default_range, default_range]``.
    Returns shape (count, nq).
    """
    lower = np.array(model.lowerPositionLimit, dtype=float)
    upper = np.array(model.upperPositionLimit, dtype=float)
    finite = np.isfinite(lower) & np.isfinite(upper) & (np.abs(lower) < 1e6) & (np.abs(upper) < 1e6) & (upper > lower)
    lower = np.where(finite, lower, -default_range)
    upper = np.where(finite, upper, default_range)
    return rng.uniform(lower, upper, size=(count, model.nq))


@pytest.fixture(scope="session")
def random_configuration():
    """``random_configuration(model, rng, count)``: positions within the joint limits, (count, nq)."""
    return _random_configuration


@pytest.fixture
def write_urdf(tmp_path: Path):
    """``write_urdf(name, text)``: write a URDF into the test's tmp folder, return its path."""

    def _write(name: str, text: str) -> Path:
        path = tmp_path / f"{name}.urdf"
        path.write_text(text)
        return path

    return _write


# -- the test-suite layout: what the default run leaves out, and the opt-in native library ---------

#: Test files whose every test is marked ``slow``: left out of the default run (``addopts`` of
#: pyproject.toml has ``-m "not slow"``), run by ``.ci/run`` (``python3 -m pytest -q -m slow``)
#: and by ``python3 -m pytest -m "slow or not slow"``. Each is slow for the reason given (whole
#: processes, browsers, long simulations); single slow tests elsewhere carry ``@pytest.mark.slow``.
SLOW_FILES = {
    "test_wheel.py": "builds the sdist and wheel and installs it in a new virtualenv",
    "test_notebooks.py": "executes the five notebooks in Jupyter kernels",
    "test_faults.py": "signals sent to whole runs at several points, tmpfs mounts",
    "test_hostile_inputs.py": "one `adaptrack` process per refused input",
    "test_report.py": "renders report pages in headless Chromium",
    "test_viz.py": "meshcat servers and headless Chromium",
    "test_viz_cli.py": "meshcat servers and headless Chromium",
    "test_run_jobs.py": "whole runs on 1 and 3 threads, signals during 400 s loops",
    "test_memory.py": "every engine in chunks of 1 and 7 steps, traced peaks",
    "test_sweep.py": "local Dask clusters",
    "test_sweep_resume.py": "local Dask clusters, interrupted sweeps",
    "test_mujoco_scenarios.py": "every payload scenario on MuJoCo",
    "test_scenarios_bundled.py": "every bundled scenario run whole",
    "test_cache_faults.py": "whole processes on corrupt and fresh caches",
    "test_plot_workers.py": "figure workers forked and killed",
}


def pytest_collection_modifyitems(config, items):
    """Mark every test of :data:`SLOW_FILES` ``slow``."""
    for item in items:
        if item.path.name in SLOW_FILES:
            item.add_marker(pytest.mark.slow)


#: The native engine is built on first use (about 10 s of CPU and 0.65 GB, once per installation,
#: into ``~/.cache/adaptrack`` or ``$ADAPTRACK_CACHE``): after the quick start's first command it
#: is there, and the tests build it otherwise, as any first run would. Where it cannot be built
#: (no C++ compiler) the tests that need it skip, saying why, unless ``ADAPTRACK_TEST_NATIVE=build``
#: (``.ci/run`` sets it): then it must build.
NATIVE_BUILD_VARIABLE = "ADAPTRACK_TEST_NATIVE"


def native_bridge_or_skip():
    """The loaded native bridge (built now if needed); skip where it cannot be built, unless CI.

    Raises:
        adaptrack.engines.native.NativeUnavailable: With ``ADAPTRACK_TEST_NATIVE=build``, when it cannot
            be built or loaded (CI must not skip these tests).
    """
    from adaptrack.engines import native

    if os.environ.get(NATIVE_BUILD_VARIABLE) == "build":
        return native.bridge(wait=True)
    try:
        bridge = native.bridge()
        reason = None if bridge is not None else native.unavailable()
    except native.NativeUnavailable as exc:
        bridge, reason = None, str(exc)
    if bridge is None:
        pytest.skip(f"the native engine cannot be built here ({reason}); {NATIVE_BUILD_VARIABLE}=build requires it")
    return bridge
