"""Time ``adaptrack identify`` on a 21 s log at 1 kHz of a 7-DOF arm (Panda), whole process.

Usage (from the repository root)::

    PYTHONPATH=src python3 benchmarks/identify.py [--repeat 3] [--cutoff-study] [--out benchmarks/identify.json]

The log: a Panda carrying a 2 kg tool along a 5-harmonic Fourier excitation, torques by RNEA
plus viscous and Coulomb friction, then 2 % multiplicative torque noise and 1e-4 rad position
noise (21 000 rows, 22 columns, CSV). Timed, each as a fresh process (interpreter start,
imports, reading, filtering, the stacked regressor, the fits, the M(q) check at 10 000
configurations, every output file):

* ``ols``: base-parameter least squares, outputs without plots and with;
* ``consistent``: least squares and the LMI-constrained fit (cvxpy + Clarabel), with plots;

and ``consistent`` with ``--decimate 5`` (200 Hz kept: its Nyquist frequency five times the 20 Hz cut-off),
beside the floor: the time of the regressor evaluations alone (one
``pin.computeJointTorqueRegressor`` per kept sample, in one Python loop). The load average is
recorded with the times: the machine is shared, so each process's CPU time (user + system)
is recorded too: what the wall time would be on an idle core.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "identify"))  # identify_support: the analytic log


def make_log(path: Path) -> Path:
    import pyarrow.csv as pa_csv
    from identify_support import analytic_log

    from adaptrack.io.tables import csv_bytes

    analytic_log(path, "panda", duration=21.0, rate=1000.0, seed=5, base_frequency=0.1)
    table = pa_csv.read_csv(path)
    header = list(table.column_names)
    data = np.column_stack([table.column(c).to_numpy() for c in header])
    rng = np.random.default_rng(0)
    for i, name in enumerate(header):
        if name.startswith("tau_"):
            data[:, i] *= 1.0 + 0.02 * rng.standard_normal(data.shape[0])
        elif name.startswith("q_"):
            data[:, i] += 1e-4 * rng.standard_normal(data.shape[0])
    path.write_bytes(csv_bytes(header, data))
    return path


def regressor_floor(samples: int) -> tuple[float, float]:
    """Wall and CPU seconds for ``samples`` joint-torque regressor evaluations of the Panda (the floor)."""
    from adaptrack.model.identifiability import random_states
    from adaptrack.model.robots import load_robot

    model = load_robot("panda").model
    data = model.createData()
    q, dq, ddq = random_states(model, samples, np.random.default_rng(0))
    start, cpu = time.perf_counter(), time.process_time()
    for k in range(samples):
        pin.computeJointTorqueRegressor(model, data, q[k], dq[k], ddq[k])
    return time.perf_counter() - start, time.process_time() - cpu


def timed(args: list[str], out: Path) -> tuple[float, float, dict]:
    """Wall time and CPU time (user + system, all threads) of one ``adaptrack identify`` process."""
    import resource

    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "adaptrack", "identify", *args, "--out", str(out)],
        capture_output=True,
        text=True,
        env=env,
    )
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        raise SystemExit(proc.stderr)
    data = json.loads((out / "identification.json").read_text())
    return wall, cpu, data


def cutoff_study(cutoffs=(0.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0), seed: int = 11) -> list[dict]:
    """How the cut-off moves the result, on a simulated noisy log with known truth.

    The log: the excitation run of ``tests/identify/identify_support.py`` (Panda + 2 kg tool, Coulomb
    friction, sensor noise on q and dq, 2 % torque noise; the commanded torque and the noisy
    measurements are logged). Per cut-off: the payload's mass and CoM errors, the residual,
    and the whole arm's base-parameter error against the truth.
    """
    from identify_support import COULOMB, COULOMB_SMOOTHING, measured_log, scenario

    from adaptrack.identify import Processing, identify
    from adaptrack.identify.export import body_summary
    from adaptrack.model.parameters import ParameterSpace

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        log, truth = measured_log(Path(tmp), scenario("panda", seed, noise=True), "study")
        payload, robot = truth["payload"], truth["robot"]
        plant = robot.with_payloads([payload])
        for cutoff in cutoffs:
            processing = Processing(cutoff=cutoff)
            p = identify(
                log,
                robot,
                payload_only=payload.frame,
                friction="viscous,coulomb",
                coulomb_smoothing=COULOMB_SMOOTHING,
                processing=processing,
                pd_samples=0,
            )
            s = body_summary(p.x_ls[:10])
            arm = identify(
                log,
                robot,
                friction="viscous,coulomb",
                coulomb_smoothing=COULOMB_SMOOTHING,
                processing=processing,
                pd_samples=0,
            )
            theta = np.zeros(arm.problem.size)
            theta[: 10 * robot.nv] = ParameterSpace.for_robot(robot).theta_of(plant)[: 10 * robot.nv]
            theta[arm.problem.friction_slice("viscous")] = robot.model.damping
            theta[arm.problem.friction_slice("coulomb")] = COULOMB["panda"]
            phi = arm.base.K @ theta
            rows.append(
                {
                    "cutoff_hz": cutoff,
                    "payload_mass_error_percent": 100 * (s["mass"] - payload.mass) / payload.mass,
                    "payload_com_error_mm": 1000 * float(np.linalg.norm(np.array(s["com"]) - np.array(payload.com))),
                    "payload_mass_relative_std_percent": float(p.ls.relative_std[0]),
                    "payload_relative_error_percent": 100 * p.relative_error["least_squares"],
                    "arm_base_error_percent": 100 * float(np.linalg.norm(arm.ls.phi - phi) / np.linalg.norm(phi)),
                    "arm_relative_error_percent": 100 * arm.relative_error["least_squares"],
                }
            )
            print(rows[-1])
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path, default=REPO / "benchmarks" / "identify.json")
    parser.add_argument("--cutoff-study", action="store_true", help="also measure how the cut-off moves the result")
    options = parser.parse_args()
    study = cutoff_study() if options.cutoff_study else None
    with tempfile.TemporaryDirectory() as tmp:
        log = make_log(Path(tmp) / "panda_21s.csv")
        cases = {
            "ols, no plots": ["--no-plots"],
            "ols": [],
            "consistent": ["--estimator", "consistent"],
            "consistent, --decimate 5": ["--estimator", "consistent", "--decimate", "5"],
        }
        results = {}
        for name, extra in cases.items():
            walls, cpus, stages = [], [], None
            for k in range(options.repeat):
                wall, cpu, data = timed([str(log), "--robot", "panda", *extra], Path(tmp) / f"out_{k}")
                walls.append(wall)
                cpus.append(cpu)
                stages = data["timings_s"]
                if "decimate" not in name:
                    samples = data["logs"][0]["samples_used"]
            results[name] = {
                "wall_s": walls,
                "best_wall_s": min(walls),
                "cpu_s": cpus,
                "best_cpu_s": min(cpus),
                "stages_s_last": stages,
                "relative_error": data["relative_error"],
                "samples_used": data["logs"][0]["samples_used"],
            }
            print(
                f"{name}: best wall {min(walls):.2f} s, best CPU {min(cpus):.2f} s of {options.repeat} (stages: "
                + ", ".join(f"{k} {v:.2f}" for k, v in stages.items())
                + ")"
            )
        floors = [regressor_floor(samples) for _ in range(options.repeat)]
        floor, floor_cpu = min(f[0] for f in floors), min(f[1] for f in floors)
        print(f"floor: {samples} regressor evaluations {floor:.2f} s wall, {floor_cpu:.2f} s CPU")
    load = os.getloadavg()
    report = {
        "log": "panda, 21 s at 1 kHz (21000 rows), 2 % torque and 1e-4 rad position noise",
        "samples_used": samples,
        "regressor_floor_s": floor,
        "regressor_floor_cpu_s": floor_cpu,
        "cases": results,
        "load_average": list(load),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    if study is None and options.out.exists():  # keep the study of an earlier run
        study = json.loads(options.out.read_text()).get("cutoff_study")
    if study is not None:
        report["cutoff_study"] = study
    options.out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; wrote {options.out}")


if __name__ == "__main__":
    main()
