"""Slotine & Li's two-link example, from the book, against a NumPy implementation of its H, h.

Applied Nonlinear Control (Slotine & Li 1991), ch. 9; IJRR 6(3) 1987. The arm (horizontal
plane) in ``robots/slotine_li_two_link.urdf`` is built from the book's physical parameters;
everything the book writes in terms of them is written again here, by hand:

.. math:: H_{11} = a_1 + 2a_3\\cos q_2 + 2a_4\\sin q_2,\\quad H_{12} = a_2 + a_3\\cos q_2 + a_4\\sin q_2,
          \\quad H_{22} = a_2,\\quad h = a_3\\sin q_2 - a_4\\cos q_2,

.. math:: C = \\begin{bmatrix} -h\\dot q_2 & -h(\\dot q_1 + \\dot q_2) \\\\ h\\dot q_1 & 0 \\end{bmatrix}.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.outputs.run_outputs import summary
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "slotine_li_two_link.yaml"

# The book's physical parameters.
M1, L1, LC1, I1 = 1.0, 1.0, 0.5, 0.12
ME, DELTA_E, IE, LCE = 2.0, math.radians(30.0), 0.25, 0.6
A_TRUE = np.array(
    [
        I1 + M1 * LC1**2 + IE + ME * LCE**2 + ME * L1**2,
        IE + ME * LCE**2,
        ME * L1 * LCE * math.cos(DELTA_E),
        ME * L1 * LCE * math.sin(DELTA_E),
    ]
)


def book_H(q, a=A_TRUE):
    c, s = math.cos(q[1]), math.sin(q[1])
    h12 = a[1] + a[2] * c + a[3] * s
    return np.array([[a[0] + 2 * a[2] * c + 2 * a[3] * s, h12], [h12, a[1]]])


def book_C(q, dq, a=A_TRUE):
    h = a[2] * math.sin(q[1]) - a[3] * math.cos(q[1])
    return np.array([[-h * dq[1], -h * (dq[0] + dq[1])], [h * dq[0], 0.0]])


def book_Y(q, dq, dq_r, ddq_r):
    """The book's regressor: Y a = H(q) q''_r + C(q, q') q'_r, linear in a (columns: a1..a4)."""
    return np.column_stack(
        [book_H(q, e) @ ddq_r + book_C(q, dq, e) @ dq_r for e in np.eye(4)]
    )  # H and C are linear in a: column k is the torque of a = e_k


@pytest.fixture(scope="module")
def prepared():
    return prepare(load_scenario(SCENARIO))


def test_the_urdf_has_the_books_dynamics(prepared, rng):
    model = prepared.robot.model
    data = model.createData()
    for q, dq in zip(rng.uniform(-3, 3, (20, 2)), rng.normal(scale=2.0, size=(20, 2))):
        pin.crba(model, data, q)
        mass = np.triu(data.M) + np.triu(data.M, 1).T
        assert np.max(np.abs(mass - book_H(q))) <= 1e-9
        coriolis = pin.computeCoriolisMatrix(model, data, q, dq)
        assert np.max(np.abs(coriolis @ dq - book_C(q, dq) @ dq)) <= 1e-9
        assert np.max(np.abs(pin.computeGeneralizedGravity(model, data, q))) <= 1e-12  # horizontal plane


def test_the_lumped_parameters_are_the_books(prepared, rng):
    controller = prepared.controllers[0]
    param = controller.parameterization
    assert param.names == ("a1", "a2", "a3", "a4")
    truth = param.from_full(param.space.theta_of(prepared.robot.model))
    assert np.allclose(truth, A_TRUE, rtol=1e-12, atol=1e-12)
    assert np.array_equal(controller.initial_estimates, np.zeros(4))
    # The controller's model is exactly the book's Y a: adapted regressor Y P = book's Y, held part Y theta_k = 0.
    dyn = controller.dynamics
    for q, dq, dq_r, ddq_r in rng.normal(size=(10, 4, 2)):
        full = dyn.slotine_li_regressor(q, dq, dq_r, ddq_r)
        assert np.max(np.abs(param.adapted_regressor(full) - book_Y(q, dq, dq_r, ddq_r))) <= 1e-9
        assert np.max(np.abs(full @ param.known)) <= 1e-9


def _book_closed_loop(dt, duration, lam, kd, gamma):
    """RK4 on [q, q', a-hat] with the book's H, C, Y: the adaptive controller of the book, in NumPy."""
    amp = np.array([math.radians(30.0), math.radians(45.0)])
    w = 2 * math.pi

    def desired(t):
        return amp * (1 - math.cos(w * t)), amp * w * math.sin(w * t), amp * w * w * math.cos(w * t)

    def rhs(t, x):
        q, dq, a = x[:2], x[2:4], x[4:]
        qd, dqd, ddqd = desired(t)
        e, de = q - qd, dq - dqd
        dq_r, ddq_r, s = dqd - lam * e, ddqd - lam * de, de + lam * e
        Y = book_Y(q, dq, dq_r, ddq_r)
        tau = Y @ a - kd * s
        ddq = np.linalg.solve(book_H(q), tau - book_C(q, dq) @ dq)
        return np.concatenate([dq, ddq, -gamma * (Y.T @ s)])

    n = int(round(duration / dt))
    x = np.zeros(8)
    states = [x.copy()]
    for k in range(n):
        t = k * dt
        k1 = rhs(t, x)
        k2 = rhs(t + dt / 2, x + dt / 2 * k1)
        k3 = rhs(t + dt / 2, x + dt / 2 * k2)
        k4 = rhs(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        states.append(x.copy())
    return np.array(states)


@pytest.fixture(scope="module")
def outcome(prepared):
    return prepared.execute()


def test_adaptive_run_equals_the_books_closed_loop_in_numpy(outcome):
    result = outcome.main
    book = _book_closed_loop(1e-3, 3.0, 20.0, 100.0, np.array([0.03, 0.05, 0.1, 0.3]))
    assert result.completed and book.shape == (result.time.size, 8) and np.isfinite(book).all()
    assert np.max(np.abs(result.q - book[:, :2])) <= 1e-9
    assert np.max(np.abs(result.dq - book[:, 2:4])) <= 1e-9
    assert np.max(np.abs(result.theta_hat - book[:, 4:])) <= 1e-9


def test_adaptive_against_computed_torque_and_pd_on_the_half_model(outcome):
    record = summary(outcome)["controllers"]
    assert record["computed_torque_50"]["model"] == {"scaled": 0.5} and record["pd_50"]["model"] == {"scaled": 0.5}
    rmse = {name: entry["rmse"] for name, entry in record.items()}
    print("RMSE [rad]:", rmse, "max |e| [deg]:", {n: math.degrees(e["max_abs_error"]) for n, e in record.items()})
    assert all(np.isfinite(v) for v in rmse.values())
    # Adapting from zero beats computed torque with half the inertias and PD on the same model, each with
    # its default gains: computed torque's are model-independent with both error poles at Lambda = 20
    # (K_v = 40, K_p = 400 1/s^2, docs/baselines.md), softer on this model than PD's K_p = K_D Lambda =
    # 2000 N m/rad, so here PD tracks closer (0.3 derived computed torque's gains from the 50 % model).
    assert rmse["slotine_li"] < min(rmse["computed_torque_50"], rmse["pd_50"]) / 5
    assert record["computed_torque_50"]["gains"]["K_p"] == [[400.0, 0.0], [0.0, 400.0]]
    assert record["computed_torque_50"]["gains"]["K_v"] == [[40.0, 0.0], [0.0, 40.0]]
    # Tracking converges while the estimates move off zero without reaching the book's a in 3 s.
    final = outcome.main.theta_hat[-1]
    assert np.all(final > 0) and np.linalg.norm(final - A_TRUE) > 0.1


def test_the_docs_textbook_numbers_are_this_run(outcome):
    # docs/baselines.md's table is the bundled scenario's result with the default baselines, to its
    # printed digits (not typed from memory): re-run and compared.
    text = (SCENARIO.parents[1] / "docs" / "baselines.md").read_text()
    table = text.split("<!-- textbook-table:")[1]
    rows = {}
    for line in table.splitlines()[3:]:
        if not line.startswith("| `"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = cells[3:]
    record = summary(outcome)["controllers"]
    assert set(rows) == set(record)
    for name, cells in rows.items():
        entry = record[name]
        assert entry["last_window"] == 1.5
        expected = [
            f"{entry['rmse']:.6f}",
            f"{entry['rmse_last1.5']:.6f}",
            f"{entry['max_abs_error']:.6f}",
            f"{entry['effort']['torque_rms']:.4g}",
            entry["status"],
        ]
        assert cells == expected, (name, cells, expected)
