"""Desired trajectories: analytic derivatives against finite differences, boundary behaviour."""

from __future__ import annotations

import numpy as np
import pytest

from adaptrack.control.trajectories import Quintic, Setpoint, SineSum, sines
from adaptrack.errors import InvalidParameter


def _central_difference(trajectory, times, h=1e-5):
    q_plus, dq_plus, _ = trajectory.sample(times + h)
    q_minus, dq_minus, _ = trajectory.sample(times - h)
    return (q_plus - q_minus) / (2 * h), (dq_plus - dq_minus) / (2 * h)


def test_sines_values_and_derivatives(rng):
    traj = sines([0.1, -0.2], [[(0.6, 0.5, 0.0), (0.2, 1.2, 0.3)], [(0.4, 2.0, 1.0)]])
    assert isinstance(traj, SineSum) and traj.nv == 2
    t = rng.uniform(0.0, 20.0, 200)
    q, dq, ddq = traj.sample(t)
    assert np.isfinite(q).all() and np.isfinite(dq).all() and np.isfinite(ddq).all()
    # Closed form, written out.
    assert np.allclose(q[:, 0], 0.1 + 0.6 * np.sin(0.5 * t) + 0.2 * np.sin(1.2 * t + 0.3), rtol=0, atol=1e-15)
    assert np.allclose(q[:, 1], -0.2 + 0.4 * np.sin(2.0 * t + 1.0), rtol=0, atol=1e-15)
    fd_dq, fd_ddq = _central_difference(traj, t)
    assert np.allclose(dq, fd_dq, rtol=0, atol=1e-8)
    assert np.allclose(ddq, fd_ddq, rtol=0, atol=1e-8)
    # evaluate() agrees with sample().
    q1, dq1, ddq1 = traj.evaluate(t[3])
    assert np.array_equal(q1, q[3]) and np.array_equal(dq1, dq[3]) and np.array_equal(ddq1, ddq[3])


def test_lesson_desired_motion():
    traj = sines([0.0], [[(0.6, 0.5, 0.0), (0.2, 1.2, 0.0)]])
    q, dq, ddq = traj.evaluate(0.0)
    assert q[0] == 0.0 and dq[0] == pytest.approx(0.54, abs=1e-15) and ddq[0] == 0.0


def test_sines_rejects_bad_input():
    with pytest.raises(InvalidParameter, match="finite"):
        sines([0.0], [[(np.nan, 1.0, 0.0)]])
    with pytest.raises(InvalidParameter, match="amplitudes has 1 joints, offsets 2"):
        SineSum((0.0, 0.0), ((1.0,),), ((1.0,), (1.0,)), ((0.0,), (0.0,)))


def test_setpoint_has_zero_derivatives():
    traj = Setpoint((0.3, -1.0, 2.0))
    q, dq, ddq = traj.sample(np.linspace(0.0, 5.0, 11))
    assert traj.nv == 3
    assert np.array_equal(q, np.tile([0.3, -1.0, 2.0], (11, 1)))
    assert not np.any(dq) and not np.any(ddq)
    with pytest.raises(InvalidParameter):
        Setpoint((np.inf,))


@pytest.fixture
def quintic():
    return Quintic((0.5, 1.5, 3.0), ((0.0, 1.0), (1.0, -0.5), (0.2, 0.3)))


def test_quintic_derivatives_match_finite_differences(quintic, rng):
    # Stay clear of the waypoints, where the finite-difference stencil straddles segments.
    t = np.concatenate([rng.uniform(0.51, 1.49, 100), rng.uniform(1.51, 2.99, 100)])
    q, dq, ddq = quintic.sample(t)
    assert np.isfinite(q).all() and np.isfinite(dq).all() and np.isfinite(ddq).all()
    fd_dq, fd_ddq = _central_difference(quintic, t)
    assert np.allclose(dq, fd_dq, rtol=0, atol=1e-7)
    assert np.allclose(ddq, fd_ddq, rtol=0, atol=1e-6)


def test_quintic_boundaries(quintic):
    times = np.array([0.0, 0.5, 1.5, 3.0, 4.0])
    q, dq, ddq = quintic.sample(times)
    expected = np.array([[0.0, 1.0], [0.0, 1.0], [1.0, -0.5], [0.2, 0.3], [0.2, 0.3]])
    assert np.allclose(q, expected, rtol=0, atol=1e-15)
    assert np.allclose(dq, 0.0, rtol=0, atol=1e-15) and np.allclose(ddq, 0.0, rtol=0, atol=1e-15)
    # Midpoint of a segment: half-way, with the peak velocity 15/8 * delta / T and zero acceleration.
    q_mid, dq_mid, ddq_mid = quintic.evaluate(1.0)
    assert np.allclose(q_mid, [0.5, 0.25], rtol=0, atol=1e-15)
    assert np.allclose(dq_mid, 1.875 * np.array([1.0, -1.5]) / 1.0, rtol=0, atol=1e-13)
    assert np.allclose(ddq_mid, 0.0, rtol=0, atol=1e-12)
    # Continuity of velocity and acceleration across the interior waypoint.
    eps = 1e-7
    _, dq_l, ddq_l = quintic.evaluate(1.5 - eps)
    _, dq_r, ddq_r = quintic.evaluate(1.5 + eps)
    assert np.allclose(dq_l, dq_r, atol=1e-5) and np.allclose(ddq_l, ddq_r, atol=1e-4)


def test_quintic_rejects_bad_times():
    with pytest.raises(InvalidParameter, match="strictly increasing"):
        Quintic((0.0, 0.0), ((0.0,), (1.0,)))
    with pytest.raises(InvalidParameter, match="at least two"):
        Quintic((0.0,), ((0.0,),))
