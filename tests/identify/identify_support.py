"""Simulated identification logs with known truth, shared by tests/test_identify_*.py.

A log is an adaptrack run: computed torque (nominal model) tracking a random Fourier excitation
on a plant carrying a payload, optionally with the plant's sensor noise (on q, dq) and torque
noise. The *measured* log holds what a real arm's log would: q + the plant's sensor-noise
draws, dq + its draws, and the commanded torque (the plant applies it times 1 + sigma xi).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ruamel.yaml import YAML

from adaptrack.control.trajectories import Fourier
from adaptrack.io.tables import csv_bytes
from adaptrack.model.robots import finite_joint_limits, load_robot
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

PAYLOADS = {
    "panda": {
        "name": "tool",
        "frame": "panda_hand_tcp",
        "mass": 2.0,
        "com": [0.01, -0.02, 0.04],
        "shape": {"box": [0.08, 0.06, 0.10]},
    },
    "ur5": {
        "name": "tool",
        "frame": "tool0",
        "mass": 3.0,
        "com": [0.0, 0.02, 0.06],
        "shape": {"cylinder": [0.04, 0.12]},
    },
}


#: Plant Coulomb friction [N m] per joint, and its smoothing [rad/s] (what identify is told).
COULOMB = {"panda": [1.0, 1.0, 1.0, 1.0, 0.3, 0.3, 0.1], "ur5": [2.0, 2.0, 1.5, 0.5, 0.5, 0.2]}
COULOMB_SMOOTHING = 0.1


def fourier(robot, seed: int, harmonics: int = 5, base_frequency: float = 0.1, fill: float = 0.7) -> dict:
    """Random Fourier coefficients scaled to stay within ``fill`` of the position and velocity limits."""
    rng = np.random.default_rng(seed)
    lower, upper, vmax = finite_joint_limits(robot.model, 3.0)
    vmax = np.minimum(vmax, 1.5)
    mid, half = 0.5 * (upper + lower), 0.5 * (upper - lower)
    a = rng.normal(size=(robot.nv, harmonics))
    b = rng.normal(size=(robot.nv, harmonics))
    traj = Fourier(base_frequency, tuple(mid), tuple(map(tuple, a)), tuple(map(tuple, b)))
    ext = traj.extremes()
    swing = np.maximum(ext["q_max"] - mid, mid - ext["q_min"])
    scale = np.minimum(fill * half / swing, fill * vmax / ext["dq_max"])
    a, b = a * scale[:, None], b * scale[:, None]
    return {
        "type": "fourier",
        "base_frequency": base_frequency,
        "offsets": mid.tolist(),
        "a": a.tolist(),
        "b": b.tolist(),
    }


def scenario(
    robot_name: str,
    seed: int,
    *,
    noise: bool,
    duration: float = 21.0,
    coulomb: bool = True,
    payload: dict | None = None,
) -> dict:
    """An excitation run's scenario (computed torque on the nominal model, payload on the plant)."""
    robot = load_robot(robot_name)
    plant: dict = {}
    if coulomb:  # light on the wrists: f_c / (eps M) is a stiff mode of the plant
        plant["coulomb"] = COULOMB[robot_name]
        plant["coulomb_smoothing"] = COULOMB_SMOOTHING
    if noise:
        plant["sensor_noise"] = {"q": 1e-4, "dq": 2e-3}
        plant["torque_noise"] = 0.02
    return {
        "name": f"{robot_name}_identify_excite",
        "seed": int(seed),
        "robot": {"name": robot_name},
        "payloads": [payload or PAYLOADS[robot_name]],
        "plant": plant,
        "controller": {"type": "computed_torque", "gains": {"Lambda": 10.0, "K_D": 1.0, "K_p": 100.0, "K_v": 20.0}},
        "trajectory": fourier(robot, seed),
        "simulation": {"dt": 1e-3, "duration": duration},
        "outputs": {"plots": []},
    }


def write_yaml(path: Path, data: dict) -> Path:
    with open(path, "w") as handle:
        YAML().dump(data, handle)
    return path


def measured_log(tmp: Path, data: dict, name: str = "log") -> tuple[Path, dict]:
    """Run the scenario; write the measured log CSV. Returns its path and the truth."""
    file = load_scenario(write_yaml(tmp / f"{name}.yaml", data))
    prep = prepare(file, tmp / f"{name}_out")
    sim = prep.simulations[0]
    sim.diagnostics = False
    result = sim.run()
    nq, ndq, _ = sim.problem().noise
    n = result.time.size
    q = result.q + (0.0 if nq is None else nq[:n])
    dq = result.dq + (0.0 if ndq is None else ndq[:n])
    tau = result.tau_command if result.tau_command is not None else result.tau
    joints = prep.robot.joint_names
    header = ["time"] + [f"q_{j}" for j in joints] + [f"dq_{j}" for j in joints] + [f"tau_{j}" for j in joints]
    path = tmp / f"{name}.csv"
    path.write_bytes(csv_bytes(header, np.column_stack([result.time, q, dq, tau])))
    plant_model = sim.plant.dynamics[0].model
    truth = {
        "robot": prep.robot,
        "plant_model": plant_model,
        "payload": prep.payloads[0].payload,
        "coulomb": np.asarray(data["plant"].get("coulomb", [0.0] * prep.robot.nv), float),
        "damping": np.asarray(prep.robot.model.damping, float),
        "result": result,
    }
    return path, truth


def analytic_log(
    path: Path,
    robot_name: str = "panda",
    *,
    duration: float = 6.0,
    rate: float = 1000.0,
    seed: int = 0,
    payload: bool = True,
    still: tuple[int, ...] = (),
    base_frequency: float = 0.5,
    viscous: float = 0.3,
    coulomb: float = 0.5,
    smoothing: float = 0.02,
) -> tuple[Path, dict]:
    """A noise-free log computed by RNEA along a Fourier excitation (no simulation): fast, exact.

    ``still``: joints held at their offset (not excited). Returns the path and the truth (the
    plant's model with the payload, viscous and Coulomb coefficients).
    """
    import pinocchio as pin

    from adaptrack.model.rigid_body import Payload

    robot = load_robot(robot_name)
    spec = fourier(robot, seed, base_frequency=base_frequency)
    a, b = np.array(spec["a"]), np.array(spec["b"])
    a[list(still)] = 0.0
    b[list(still)] = 0.0
    traj = Fourier(base_frequency, tuple(spec["offsets"]), tuple(map(tuple, a)), tuple(map(tuple, b)))
    t = np.arange(int(round(duration * rate))) / rate
    q, dq, ddq = traj.sample(t)
    p = PAYLOADS[robot_name]
    shape = p["shape"]
    payload_obj = (
        Payload.box(p["frame"], p["mass"], shape["box"], com=p["com"])
        if "box" in shape
        else Payload.cylinder(p["frame"], p["mass"], *shape["cylinder"], com=p["com"])
    )
    model = robot.with_payloads([payload_obj] if payload else [])
    data = model.createData()
    tau = np.array([pin.rnea(model, data, q[k], dq[k], ddq[k]) for k in range(t.size)])
    tau += viscous * dq + coulomb * np.tanh(dq / smoothing)
    joints = robot.joint_names
    header = ["time"] + [f"q_{j}" for j in joints] + [f"dq_{j}" for j in joints] + [f"tau_{j}" for j in joints]
    path.write_bytes(csv_bytes(header, np.column_stack([t, q, dq, tau])))
    return path, {"robot": robot, "model": model, "payload": payload_obj, "viscous": viscous, "coulomb": coulomb}
