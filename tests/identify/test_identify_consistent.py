"""The physically consistent fit: realizable bodies, M(q) positive definite, the residual of LS."""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
import pyarrow.csv as pa_csv
import pytest
from identify_support import analytic_log

from adaptrack.cli.main import main
from adaptrack.identify import identify
from adaptrack.io.tables import csv_bytes
from adaptrack.model.physical import min_eigenvalue


def _noisy(path, out, *, torque=0.05, q=1e-3, seed=0):
    """The log with multiplicative torque noise and additive position noise."""
    table = pa_csv.read_csv(path)
    header = list(table.column_names)
    data = np.column_stack([table.column(c).to_numpy() for c in header])
    rng = np.random.default_rng(seed)
    for i, name in enumerate(header):
        if name.startswith("tau_"):
            data[:, i] *= 1.0 + torque * rng.standard_normal(data.shape[0])
        elif name.startswith("q_"):
            data[:, i] += q * rng.standard_normal(data.shape[0])
    out.write_bytes(csv_bytes(header, data))
    return out


@pytest.fixture(scope="module")
def short_noisy_log(tmp_path_factory):
    """3 s of a noisy Panda log: too short for least squares to give real bodies."""
    folder = tmp_path_factory.mktemp("consistent")
    clean, _ = analytic_log(folder / "clean.csv", duration=3.0, seed=4)
    return _noisy(clean, folder / "noisy.csv")


def _pd_count(model, theta, q) -> int:
    """M(q) positive definite at how many rows of q (CRBA on the model with these inertias)."""
    m = model.copy()
    for j in range(1, m.njoints):
        m.inertias[j] = pin.Inertia.FromDynamicParameters(theta[10 * (j - 1) : 10 * j])
    data = m.createData()
    count = 0
    for qk in q:
        M = pin.crba(m, data, qk)
        M = np.triu(M) + np.triu(M, 1).T
        count += int(np.linalg.eigvalsh(M)[0] > 0)
    return count


def test_every_body_realizable_and_mass_matrix_positive_definite(short_noisy_log, get_robot, random_configuration):
    result = identify(short_noisy_log, "panda", estimator="consistent")
    robot = get_robot("panda")
    fit = result.consistent
    assert fit.solver == "CLARABEL" and fit.status == "optimal"
    for sl in result.problem.body_slices:
        assert min_eigenvalue(fit.x[sl]) > 0.0  # every pseudo-inertia positive (semi)definite
    assert np.all(fit.min_eigenvalues > 0.0)
    q = random_configuration(robot.model, np.random.default_rng(7), 10_000)
    ls_count = _pd_count(robot.model, result.theta("least_squares"), q)
    fit_count = _pd_count(robot.model, result.theta("consistent"), q)
    print(f"M(q) positive definite at 10000 random configurations: least squares {ls_count}, consistent {fit_count}")
    assert fit_count == 10_000
    assert ls_count < 10_000  # this log is too short and noisy for least squares to give real bodies
    assert result.pd_counts["consistent"] == 10_000 and result.pd_counts["least_squares"] < 10_000
    # its residual: within 0.5 percentage points of least squares on the same log
    gap = result.relative_error["consistent"] - result.relative_error["least_squares"]
    assert 0.0 <= gap <= 0.005, result.relative_error


@pytest.mark.parametrize("distance", ["logdet", "euclidean"])
def test_prior_toward_the_urdf(short_noisy_log, distance, get_robot):
    result = identify(
        short_noisy_log,
        "panda",
        estimator="consistent",
        prior="urdf",
        prior_distance=distance,
        prior_weight=1e-3,
        pd_samples=1000,
    )
    assert result.pd_counts["consistent"] == 1000
    assert result.relative_error["consistent"] - result.relative_error["least_squares"] <= 0.005
    free = identify(short_noisy_log, "panda", estimator="consistent", pd_samples=0)
    urdf = result.problem.prior[: result.problem.n_inertial]
    # the regularized fit is nearer the URDF than the tie-broken one
    assert np.linalg.norm(result.consistent.x[: urdf.size] - urdf) < np.linalg.norm(
        free.consistent.x[: urdf.size] - urdf
    )


def test_mass_bounds_and_scs(short_noisy_log):
    result = identify(short_noisy_log, "panda", estimator="consistent", mass_bounds=0.1, solver="SCS", pd_samples=0)
    assert result.consistent.solver == "SCS"
    prior = result.problem.prior
    for sl in result.problem.body_slices:
        m0 = prior[sl][0]
        assert (1 - 0.1) * m0 - 1e-4 <= result.consistent.x[sl][0] <= (1 + 0.1) * m0 + 1e-4


def test_payload_fit_is_a_rigid_body_by_construction(tmp_path):
    clean, truth = analytic_log(tmp_path / "ur5.csv", "ur5", duration=4.0, seed=2)
    noisy = _noisy(clean, tmp_path / "ur5_noisy.csv", torque=0.05, q=2e-3, seed=3)
    result = identify(noisy, "ur5", payload_only="tool0", estimator="consistent", pd_samples=0)
    assert result.consistent.solver == "log-cholesky"
    assert result.consistent.min_eigenvalues[0] > 0.0
    print("least-squares payload pseudo-inertia min eigenvalue:", min_eigenvalue(result.x_ls[:10]))
    assert result.relative_error["consistent"] - result.relative_error["least_squares"] <= 0.005


def test_without_cvxpy(short_noisy_log, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "cvxpy", None)  # `import cvxpy` raises ImportError
    code = main(
        [
            "identify",
            str(short_noisy_log),
            "--robot",
            "panda",
            "--estimator",
            "consistent",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "pip install 'adaptrack[identify]'" in err[0]
    assert not (tmp_path / "out").exists()
    # least squares, and the payload's rigid-body fit, need no conic solver
    assert (
        main(["identify", str(short_noisy_log), "--robot", "panda", "--out", str(tmp_path / "ls"), "--no-plots"]) == 0
    )
    result = identify(short_noisy_log, "panda", payload_only="panda_hand_tcp", estimator="consistent", pd_samples=0)
    assert result.consistent.min_eigenvalues[0] > 0
