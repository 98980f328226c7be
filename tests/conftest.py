"""Shared fixtures of the test suite: cached robots, a seeded RNG and a URDF writer.

Kept small and generic on purpose; test modules build their own specific set-ups.
"""

from __future__ import annotations

import functools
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
