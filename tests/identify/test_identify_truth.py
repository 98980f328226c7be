"""Identification against known truth: simulated runs whose plant we built.

* A run's own ``trajectory.csv`` (noise-free plant, payload, Coulomb friction) identifies the
  run's plant: the base parameters of the whole arm equal K θ_true to 1e-6 relative.
* (slow) 20 seeds each of Panda and UR5 carrying a payload, with the plant's sensor noise on
  q, dq and 2 % torque noise (the log holds the noisy measurements and the commanded torque):
  payload mass within 2 %, CoM within 5 mm, inertia within the σ the fit reports.
"""

from __future__ import annotations

import numpy as np
import pytest
from identify_support import (
    COULOMB,
    COULOMB_SMOOTHING,
    PAYLOADS,
    measured_log,
    scenario,
    write_yaml,
)

from adaptrack.cli.main import main
from adaptrack.identify import Processing, identify
from adaptrack.identify.export import body_summary
from adaptrack.model.parameters import ParameterSpace
from adaptrack.model.rigid_body import Payload
from adaptrack.model.robots import load_robot


def _payload(robot_name: str) -> Payload:
    p = PAYLOADS[robot_name]
    shape = p["shape"]
    if "box" in shape:
        return Payload.box(p["frame"], p["mass"], shape["box"], com=p["com"])
    return Payload.cylinder(p["frame"], p["mass"], *shape["cylinder"], com=p["com"])


def _theta_true(robot, result) -> np.ndarray:
    """The plant's parameters in the problem's layout: inertias, viscous (URDF damping), Coulomb, offset 0."""
    plant = robot.with_payloads([_payload(robot.name)])
    inertial = ParameterSpace.for_robot(robot).theta_of(plant)[: 10 * robot.nv]
    names = result.problem.names
    theta = np.zeros(len(names))
    theta[: inertial.size] = inertial
    theta[result.problem.friction_slice("viscous")] = robot.model.damping
    theta[result.problem.friction_slice("coulomb")] = COULOMB[robot.name]
    return theta


def _payload_theta(payload: Payload) -> np.ndarray:
    """The payload's ten parameters about its frame's origin (Pinocchio's order)."""
    return payload.spatial_inertia().toDynamicParameters()


@pytest.mark.parametrize("robot_name", ["panda", pytest.param("ur5", marks=pytest.mark.slow)])
def test_a_runs_trajectory_csv_identifies_its_own_plant(robot_name, tmp_path):
    """Noise-free run → base parameters of the whole arm equal to the truth to 1e-6 relative."""
    data = scenario(robot_name, seed=3, noise=False, duration=21.0)
    path = write_yaml(tmp_path / "excite.yaml", data)
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--no-plots", "--quiet"]) == 0
    log = tmp_path / "run" / "trajectory.csv"
    result = identify(
        log, robot_name, processing=Processing(cutoff=0), coulomb_smoothing=COULOMB_SMOOTHING, pd_samples=0
    )
    robot = load_robot(robot_name)
    phi_true = result.base.K @ _theta_true(robot, result)
    error = result.ls.phi - phi_true
    assert np.linalg.norm(error) <= 1e-6 * np.linalg.norm(phi_true)
    # entry by entry: relative to the entry, or to the typical size of its column's torque
    scale = np.linalg.norm(result.ls.R, axis=0) / np.sqrt(result.ls.R.shape[0])
    torque = np.abs(error) * scale
    assert np.all((np.abs(error) <= 1e-6 * np.abs(phi_true)) | (torque <= 1e-6 * np.linalg.norm(phi_true * scale)))
    assert result.relative_error["least_squares"] < 1e-7


def _check_payload(result, payload: Payload, estimate: np.ndarray, std: np.ndarray | None) -> dict:
    s = body_summary(estimate[:10])
    mass_error = abs(s["mass"] - payload.mass) / payload.mass
    com_error = float(np.linalg.norm(np.array(s["com"]) - np.array(payload.com)))
    out = {"mass": mass_error, "com": com_error}
    if std is not None:
        out["inertia_sigmas"] = (estimate[4:10] - _payload_theta(payload)[4:10]) / std[4:10]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("robot_name", ["panda", "ur5"])
def test_payload_on_noisy_logs_20_seeds(robot_name, tmp_path):
    payload = _payload(robot_name)
    sigmas, worst = [], {"mass": 0.0, "com": 0.0, "mass_consistent": 0.0, "com_consistent": 0.0}
    for seed in range(20):
        log, _ = measured_log(tmp_path, scenario(robot_name, seed, noise=True), f"{robot_name}_{seed}")
        result = identify(
            log,
            robot_name,
            payload_only=payload.frame,
            estimator="consistent",
            friction="viscous,coulomb",
            coulomb_smoothing=COULOMB_SMOOTHING,
            pd_samples=0,
        )
        assert result.base.rank == 10 + 2 * result.problem.nv  # all ten payload parameters identifiable
        ls = _check_payload(result, payload, result.x_ls, result.ls.std)
        fit = _check_payload(result, payload, result.consistent.x, None)
        assert ls["mass"] <= 0.02 and fit["mass"] <= 0.02, (seed, ls, fit)
        assert ls["com"] <= 5e-3 and fit["com"] <= 5e-3, (seed, ls, fit)
        assert result.consistent.min_eigenvalues[0] > 0
        sigmas.append(ls["inertia_sigmas"])
        worst = {
            "mass": max(worst["mass"], ls["mass"]),
            "com": max(worst["com"], ls["com"]),
            "mass_consistent": max(worst["mass_consistent"], fit["mass"]),
            "com_consistent": max(worst["com_consistent"], fit["com"]),
        }
        log.unlink()
    sigmas = np.abs(np.array(sigmas))
    print(
        f"{robot_name}: worst {worst}; inertia |error|/σ: max {sigmas.max():.2f}, "
        f"within 1σ {np.mean(sigmas <= 1):.2f}, within 2σ {np.mean(sigmas <= 2):.2f}"
    )
    # the reported σ is honest: errors of a normal law with that σ (95 % within 2σ, none beyond 4σ)
    assert np.all(sigmas <= 4.0)
    assert np.mean(sigmas <= 2.0) >= 0.9
