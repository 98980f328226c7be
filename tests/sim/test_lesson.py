r"""The lesson's numerical experiment through ``robots/lesson_link.urdf``.

Plant :math:`2.5\ddot q + 0.8\dot q + 5\sin q = \tau`, estimates :math:`[\hat J, \hat b, \hat h]`
from :math:`[1.2, 0.2, 2.0]`, :math:`q_d = 0.6\sin 0.5t + 0.2\sin 1.2t`, :math:`\lambda = 3`,
:math:`k_s = 8`, :math:`\Gamma = \mathrm{diag}(2, 1, 1.5)`, RK4 with dt = 1 ms for 20 s. The
published figures (RMSE 0.034508 rad, final estimates 0.901339, 0.344138, 3.065208) are the
regression target, and the whole trajectory must agree with a direct NumPy implementation of
the lesson's equations written here, independent of Pinocchio.
"""

from __future__ import annotations

import numpy as np
import pytest

from adaptrack.control import SlotineLi
from adaptrack.control.gains import Gains
from adaptrack.control.laws import Gradient
from adaptrack.control.trajectories import sines
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.sim.simulation import Simulation

LUMPED = {"J": {"link.I_yy": 1}, "b": {"joint.viscous": 1}, "h": {"link.mc_z": -9.81}}
THETA_TRUE = np.array([2.5, 0.8, 5.0])
THETA0 = np.array([1.2, 0.2, 2.0])
LAMBDA, K_S = 3.0, 8.0
GAMMA = np.array([2.0, 1.0, 1.5])
DT, T_FINAL = 1e-3, 20.0


def lesson_reference():
    """The lesson's equations, integrated by hand (state x = [q, q̇, Ĵ, b̂, ĥ])."""
    j, b, h = THETA_TRUE

    def desired(t):
        return (
            0.6 * np.sin(0.5 * t) + 0.2 * np.sin(1.2 * t),
            0.3 * np.cos(0.5 * t) + 0.24 * np.cos(1.2 * t),
            -0.15 * np.sin(0.5 * t) - 0.288 * np.sin(1.2 * t),
        )

    def control(t, x):
        q, dq, est = x[0], x[1], x[2:]
        qd, dqd, ddqd = desired(t)
        e, de = q - qd, dq - dqd
        s = de + LAMBDA * e
        ddq_r = ddqd - LAMBDA * de
        y = np.array([ddq_r, dq, np.sin(q)])
        return y @ est - K_S * s, y, s

    def rhs(t, x):
        tau, y, s = control(t, x)
        ddq = (tau - b * x[1] - h * np.sin(x[0])) / j
        return np.concatenate([[x[1], ddq], -GAMMA * y * s])

    steps = int(round(T_FINAL / DT)) + 1
    x = np.concatenate([[0.0, 0.0], THETA0])
    states = np.empty((steps, 5))
    torque = np.empty(steps)
    s_log = np.empty(steps)
    for k in range(steps):
        t = k * DT
        states[k] = x
        torque[k], _, s_log[k] = control(t, x)
        if k + 1 < steps:
            k1 = rhs(t, x)
            k2 = rhs(t + DT / 2, x + DT / 2 * k1)
            k3 = rhs(t + DT / 2, x + DT / 2 * k2)
            k4 = rhs(t + DT, x + DT * k3)
            x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    q_d = desired(np.arange(steps) * DT)[0]
    return {"q": states[:, 0], "dq": states[:, 1], "est": states[:, 2:], "tau": torque, "s": s_log, "q_d": q_d}


@pytest.fixture(scope="module")
def lesson_robot():
    from adaptrack.model.robots import load_robot

    return load_robot("lesson_link")


@pytest.fixture(scope="module")
def lesson_parameterization(lesson_robot):
    space = ParameterSpace.for_robot(lesson_robot)
    return Parameterization.lumped(space, LUMPED, space.theta_of(lesson_robot.model))


@pytest.fixture(scope="module")
def adaptrack_run(lesson_robot, lesson_parameterization):
    controller = SlotineLi(
        lesson_robot.model,
        lesson_parameterization,
        Gradient(GAMMA.tolist(), 3),
        Gains.from_values(1, LAMBDA, K_S),
        THETA0,
    )
    trajectory = sines([0.0], [[(0.6, 0.5, 0.0), (0.2, 1.2, 0.0)]])
    return Simulation(lesson_robot, controller, trajectory, dt=DT, duration=T_FINAL).run()


@pytest.fixture(scope="module")
def reference():
    return lesson_reference()


def test_lumped_parameters_read_off_urdf(lesson_robot, lesson_parameterization):
    space = lesson_parameterization.space
    theta = space.theta_of(lesson_robot.model)
    phi = lesson_parameterization.from_full(theta)
    assert lesson_parameterization.names == ("J", "b", "h")
    assert np.isfinite(phi).all()
    assert np.allclose(phi, THETA_TRUE, rtol=0, atol=1e-12)
    # The URDF truth lies in the lumped set, so the controller's model structure is exact.
    assert lesson_parameterization.represents(theta)
    assert np.allclose(lesson_parameterization.to_full(phi), theta, rtol=0, atol=1e-12)


def test_published_figures(adaptrack_run):
    result = adaptrack_run
    assert result.completed
    assert np.isfinite(result.e).all() and np.isfinite(result.theta_hat).all()
    rmse = result.metrics().rmse
    final = result.theta_hat[-1]
    print(f"\nlesson: tracking RMSE {rmse:.6f} rad, final [J, b, h] = {[f'{v:.6f}' for v in final]}")
    assert f"{rmse:.6f}" == "0.034508"
    assert [f"{v:.6f}" for v in final] == ["0.901339", "0.344138", "3.065208"]
    assert result.final_estimates().keys() == {"J", "b", "h"}
    assert len(result.time) == 20001 and result.time[-1] == pytest.approx(20.0, abs=1e-12)


def test_trajectory_matches_direct_numpy_implementation(adaptrack_run, reference):
    result = adaptrack_run
    ref = reference
    for label, ours, theirs in (
        ("q", result.q[:, 0], ref["q"]),
        ("dq", result.dq[:, 0], ref["dq"]),
        ("q_d", result.q_d[:, 0], ref["q_d"]),
        ("s", result.s[:, 0], ref["s"]),
        ("tau", result.tau[:, 0], ref["tau"]),
        ("estimates", result.theta_hat, ref["est"]),
    ):
        assert np.isfinite(ours).all() and np.isfinite(theirs).all(), label
        assert ours.shape == theirs.shape, label
        error = np.max(np.abs(ours - theirs))
        assert error <= 1e-6, f"{label}: max deviation {error:.3g}"
    # The independent program itself reproduces the published figures (guards the reference).
    assert f"{np.sqrt(np.mean((ref['q'] - ref['q_d']) ** 2)):.6f}" == "0.034508"


def test_lyapunov_function_of_the_lesson(adaptrack_run):
    """V = ½ J s² + ½ θ̃ᵀΓ⁻¹θ̃ with the true J, non-increasing, and the estimates stay off the truth."""
    result = adaptrack_run
    assert result.V is not None and np.isfinite(result.V).all()
    err = result.theta_hat - THETA_TRUE
    expected = 0.5 * 2.5 * result.s[:, 0] ** 2 + 0.5 * np.sum(err**2 / GAMMA, axis=1)
    assert np.allclose(result.V, expected, rtol=1e-10, atol=1e-12)
    assert np.max(np.diff(result.V)) <= 1e-8 * result.V[0]
    # The lesson's point: V (hence tracking) is bounded, but without excitation the estimates
    # need not reach the truth, and here they do not.
    assert np.all(np.abs(result.theta_hat[-1] - THETA_TRUE) > 0.4)
