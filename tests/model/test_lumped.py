"""``lumped`` with overlapping combinations: exact reading, least-norm lift, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest

from adaptrack.errors import InvalidParameter
from adaptrack.model.identifiability import base_parameters
from adaptrack.model.parameters import Parameterization, ParameterSpace, lumped_unexplained


@pytest.fixture(scope="module")
def planar(get_robot):
    return get_robot("two_link_planar")  # joints about y, a vertical plane


def test_overlapping_combinations_read_back_exactly(planar, rng):
    space = ParameterSpace.for_robot(planar)
    theta = space.theta_of(planar.model)
    combos = {
        "a1": {"upper_arm.I_yy": 1.0, "forearm.I_yy": 1.0, "forearm.m": 0.16},
        "a2": {"forearm.I_yy": 1.0},
        "a3": {"forearm.mc_x": 0.4},
    }
    param = Parameterization.lumped(space, combos, theta)
    L = param.reading
    assert np.allclose(L @ param.basis, np.eye(3), rtol=0, atol=1e-14)
    phi = rng.normal(size=3)
    assert np.allclose(param.from_full(param.to_full(phi)), phi, rtol=0, atol=1e-14)
    # The lift is the least-norm one: P = L^+ (Moore-Penrose), an independent computation.
    assert np.allclose(param.basis, np.linalg.pinv(L), rtol=0, atol=1e-13)
    # Values read off the nominal model are what the combinations say.
    i = space.index
    expected_a1 = theta[i("upper_arm.I_yy")] + theta[i("forearm.I_yy")] + 0.16 * theta[i("forearm.m")]
    assert param.from_full(theta)[0] == pytest.approx(expected_a1, rel=1e-14)
    # Held part: known_theta minus the combined directions, so theta_k + P L theta = theta.
    assert np.allclose(param.to_full(param.from_full(theta)), theta, rtol=0, atol=1e-14)


def test_disjoint_combinations_keep_the_old_basis(planar):
    space = ParameterSpace.for_robot(planar)
    combos = {"a": {"upper_arm.m": 2.0, "upper_arm.mc_x": 1.0}, "b": {"elbow.viscous": 1.0}}
    param = Parameterization.lumped(space, combos, space.theta_of(planar.model))
    L = param.reading
    assert np.array_equal(param.basis, (L / np.sum(L**2, axis=1, keepdims=True)).T)


def test_dependent_combinations_are_refused(planar):
    space = ParameterSpace.for_robot(planar)
    combos = {
        "a1": {"upper_arm.I_yy": 1.0, "forearm.I_yy": 1.0},
        "a2": {"forearm.I_yy": 1.0},
        "a3": {"upper_arm.I_yy": 2.0},
    }
    with pytest.raises(InvalidParameter, match=r"linearly dependent: .*a1.*a2.*a3 = 0"):
        Parameterization.lumped(space, combos, space.theta_of(planar.model))


def test_unexplained_parameters_are_named():
    from adaptrack.model.robots import load_robot

    planar = load_robot("two_link_planar")  # a fresh copy: the gravity is changed
    planar.set_gravity([0.0, 0.0, 0.0])  # gravity would make the first moments visible on their own
    space = ParameterSpace.for_robot(planar)
    base = base_parameters(planar, space)
    theta = space.theta_of(planar.model)
    offset = planar.model.jointPlacements[2].translation
    l1 = float(np.linalg.norm(offset))  # the shoulder-elbow distance, along the upper arm's x axis
    assert np.allclose(offset, [l1, 0.0, 0.0])
    good = {
        "a1": {"upper_arm.I_yy": 1.0, "forearm.I_yy": 1.0, "forearm.m": l1**2},
        "a2": {"forearm.I_yy": 1.0},
        "a3": {"forearm.mc_x": l1},
        "a4": {"forearm.mc_z": l1},
    }
    assert lumped_unexplained(Parameterization.lumped(space, good, theta), base.null_basis) == ()
    # With the elbow's mass tied to its first moment instead, a1 cannot say how m2 l1^2 enters H11.
    bad = {
        "a1": {"upper_arm.I_yy": 1.0, "forearm.I_yy": 1.0},
        "a2": {"forearm.I_yy": 1.0},
        "a3": {"forearm.mc_x": l1, "forearm.m": 1.0},
    }
    names = lumped_unexplained(Parameterization.lumped(space, bad, theta), base.null_basis)
    assert "forearm.m" in names and "forearm.mc_x" in names
