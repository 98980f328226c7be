"""docs/architecture.md's worked example: a new adaptive law, written against adaptation/ only.

The law below is defined here, in the test, and nowhere else: a least-squares-gain variant of
the gradient law (Slotine & Li 1991, §8.7),

    dφ̂/dt = −P Yᵀ s,        dP/dt = −β P YᵀY P,        P(0) = Γ,

with the gain P as the law's internal state. No engine knows it; it declares itself ``custom``
and runs on the reference engine. The checks are mathematical: with β = 0 it is the gradient
law with Γ = P(0) (to rounding), and with β > 0 the identity d(P⁻¹)/dt = β YᵀY holds along the
run, P(T)⁻¹ − P(0)⁻¹ = β ∫ YᵀY dt, the integral computed independently from the logged states.
"""

from __future__ import annotations

import numpy as np
import pytest

from adaptrack.control import SlotineLi
from adaptrack.control.gains import Gains
from adaptrack.control.laws import AdaptationLaw, Gradient
from adaptrack.control.trajectories import sines
from adaptrack.engines import choose
from adaptrack.errors import InvalidParameter
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.regressor import Dynamics
from adaptrack.model.robots import load_robot
from adaptrack.sim.simulation import Simulation

TRAJ = sines([-0.6, 0.8], [[(0.7, 1.1, 0.0), (0.3, 2.3, 0.4)], [(0.8, 1.7, 1.0), (0.3, 0.6, 0.0)]])


def _least_squares_law():
    class LeastSquaresGain(AdaptationLaw):
        """dφ̂/dt = −P Yᵀ s, dP/dt = −β P YᵀY P (P flattened row-major after φ̂)."""

        name = "least_squares_gain"

        def __init__(self, gamma: np.ndarray, beta: float):
            self.gamma = np.asarray(gamma, float)
            self.beta = float(beta)
            self.p = self.gamma.shape[0]
            self.n_internal = self.p * self.p
            self.needs_context = True  # the gain is in ctx.internal

        def initial_internal(self):
            return self.gamma.reshape(-1).copy()

        def rate(self, regressor, s, phi_hat):
            raise NotImplementedError("needs its gain: called through rate_context_into")

        def rate_context_into(self, ctx, out):
            p = self.p
            gain = ctx.internal.reshape(p, p)
            y = ctx.regressor
            out[:p] = -(gain @ (y.T @ ctx.s))
            out[p:] = (-self.beta * (gain @ (y.T @ y) @ gain)).reshape(-1)

        def gain_times(self, ctx, vector):
            return ctx.internal.reshape(self.p, self.p) @ vector

        def lyapunov(self, phi_error, internal=None, phi_hat=None):
            p = self.p
            gains = np.asarray(internal).reshape(-1, p, p)
            return 0.5 * np.einsum("ni,nij,nj->n", phi_error, np.linalg.inv(gains), phi_error)

    return LeastSquaresGain


def _setup():
    robot = load_robot("two_link_planar")
    space = ParameterSpace.for_robot(robot)
    param = Parameterization.full(space)
    theta = space.theta_of(robot.model)
    gains = Gains.from_values(2, [6.0, 6.0], [12.0, 4.0])
    rng = np.random.default_rng(7)
    a = rng.normal(size=(param.size, param.size))
    gamma = 0.05 * (a @ a.T) / param.size + 0.2 * np.eye(param.size)
    return robot, param, theta, gains, gamma


def test_a_new_law_runs_on_the_reference_engine_only():
    robot, param, theta, gains, gamma = _setup()
    law = _least_squares_law()(gamma, beta=0.5)
    ctrl = SlotineLi(robot.model, param, law, gains, param.from_full(theta) * 0.7)
    assert law.declaration.form == "custom" and ctrl.declaration.law.internal_states == param.size**2
    sim = Simulation(robot, ctrl, TRAJ, dt=1e-3, duration=0.05)
    assert sim.plan.engine == "reference"
    with pytest.raises(InvalidParameter, match="engine 'native' cannot run this simulation: law 'least_squares_gain'"):
        Simulation(robot, ctrl, TRAJ, dt=1e-3, duration=0.05, engine="native").run()


def test_with_beta_zero_it_is_the_gradient_law():
    robot, param, theta, gains, gamma = _setup()
    phi0 = param.from_full(theta) * 0.7
    ls = SlotineLi(robot.model, param, _least_squares_law()(gamma, beta=0.0), gains, phi0)
    gradient = SlotineLi(robot.model, param, Gradient(gamma, param.size), gains, phi0)
    a = Simulation(robot, ls, TRAJ, dt=1e-3, duration=1.0).run()
    b = Simulation(robot, gradient, TRAJ, dt=1e-3, duration=1.0, engine="reference").run()
    for field in ("q", "dq", "theta_hat", "tau", "V"):
        x, y = getattr(a, field), getattr(b, field)
        assert np.all(np.isfinite(x)) and np.abs(x - y).max() <= 1e-12 * max(1.0, np.abs(y).max()), field


def test_the_inverse_gain_grows_by_the_integral_of_the_regressor_gram():
    robot, param, theta, gains, gamma = _setup()
    beta = 0.5
    ctrl = SlotineLi(robot.model, param, _least_squares_law()(gamma, beta=beta), gains, param.from_full(theta) * 0.7)
    sim = Simulation(robot, ctrl, TRAJ, dt=1e-3, duration=1.0)
    problem = sim.problem()
    engine, plan = choose(problem)
    logged = engine.run(problem, plan)
    assert logged.divergence is None
    nv, p = robot.nv, param.size
    gains_logged = logged.states[:, 2 * nv + p :].reshape(-1, p, p)
    assert np.allclose(gains_logged[0], gamma, rtol=0, atol=0)
    assert np.abs(gains_logged[-1] - gains_logged[-1].T).max() <= 1e-12 * np.abs(gains_logged[-1]).max()
    # β ∫ YᵀY dt from the logged states (Simpson's rule on the 1 ms grid), Y the adapted regressor.
    q, dq = logged.states[:, :nv], logged.states[:, nv : 2 * nv]
    lam = gains.Lambda
    e, de = q - problem.q_d, dq - problem.dq_d
    dq_r, ddq_r = problem.dq_d - e @ lam.T, problem.ddq_d - de @ lam.T
    dyn = Dynamics.for_space(robot.model, param.space)
    grams = np.empty((q.shape[0], p, p))
    for k in range(q.shape[0]):
        y = param.adapted_regressor(dyn.slotine_li_regressor(q[k], dq[k], dq_r[k], ddq_r[k]))
        grams[k] = y.T @ y
    weights = np.ones(q.shape[0])
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    integral = np.tensordot(weights, grams, axes=1) * sim.dt / 3.0
    growth = np.linalg.inv(gains_logged[-1]) - np.linalg.inv(gamma)
    assert np.abs(growth).max() > 1.0  # the identity is tested on a real change, not on noise
    assert np.abs(growth - beta * integral).max() <= 1e-6 * np.abs(growth).max()
