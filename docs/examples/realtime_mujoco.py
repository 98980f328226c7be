"""Drive MuJoCo in wall-clock real time at 1 kHz with the step API, as a robot driver would.

Every millisecond of wall-clock time: wake up, read the joint state, ``tau = ctrl.step(t, q, dq)``,
send the torque, let the "robot" (MuJoCo, one 1 ms step) move. The loop reports its deadline
misses (an iteration that ended after its period) and its wake-up jitter (how late each
iteration started against its schedule), with the step API's own worst call time.

    PYTHONPATH=src python3 docs/examples/realtime_mujoco.py [--seconds 5] [--scenario panda_payload]

A desktop OS is no real-time system: on a loaded machine misses happen, and the report says how
many. The schedule is absolute (iteration k starts at t0 + k T), so one late iteration does not
shift the ones after it.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from adaptrack.engines.mujoco_plant import MujocoPlant, MujocoSettings
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

REPO = Path(__file__).resolve().parents[2]


def run(scenario: str = "panda_payload", seconds: float = 5.0, rate: float = 1000.0) -> dict:
    """The real-time loop; returns its report (times in microseconds)."""
    prepared = prepare(load_scenario(REPO / "scenarios" / f"{scenario}.yaml"))
    controller, trajectory = prepared.controllers[0], prepared.trajectory
    period = 1.0 / rate
    ctrl = controller.stepper(trajectory, rate)
    plant = MujocoPlant(prepared.robot, prepared.payloads, MujocoSettings(timestep=period))
    sim = prepared.simulations[0]
    plant.reset(sim.q0, sim.dq0)
    ctrl.step(0.0, plant.q, plant.dq)  # the first call loads the compiled kernels: before the clock starts
    ctrl.reset()
    steps = int(round(seconds * rate))
    lateness = np.empty(steps)
    errors = np.empty((steps, prepared.robot.nv))
    misses = 0
    clock = time.perf_counter
    start = clock()
    for k in range(steps):
        due = start + k * period
        while True:  # sleep most of the wait, spin the rest
            remaining = due - clock()
            if remaining <= 0:
                break
            if remaining > 3e-4:
                time.sleep(remaining - 2e-4)
        woke = clock()
        lateness[k] = woke - due
        t = k * period
        q, dq = plant.q, plant.dq
        tau = ctrl.step(t, q, dq)
        plant.set_torque(tau)
        plant.step()
        errors[k] = q - trajectory.evaluate(t)[0]
        if clock() > due + period:
            misses += 1
    elapsed = clock() - start
    return {
        "scenario": scenario,
        "rate_hz": rate,
        "iterations": steps,
        "wall_time_s": elapsed,
        "deadline_misses": misses,
        "jitter_median_us": float(np.median(lateness) * 1e6),
        "jitter_p99_us": float(np.percentile(lateness, 99) * 1e6),
        "jitter_max_us": float(lateness.max() * 1e6),
        "step_mean_us": ctrl.mean_call_time * 1e6,
        "step_worst_us": ctrl.worst_call_time * 1e6,
        "tracking_rmse_rad": float(np.sqrt(np.mean(errors**2))),
        "load_average_1min": os.getloadavg()[0],
        "cores": os.cpu_count(),
    }


def main() -> None:
    """Run the 1 kHz loop on MuJoCo and print its deadline misses and jitter."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="panda_payload")
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--rate", type=float, default=1000.0)
    args = parser.parse_args()
    report = run(args.scenario, args.seconds, args.rate)
    print(
        f"{report['scenario']}: {report['iterations']} iterations at {report['rate_hz']:g} Hz "
        f"in {report['wall_time_s']:.3f} s wall-clock"
    )
    print(
        f"deadline misses: {report['deadline_misses']} ({100 * report['deadline_misses'] / report['iterations']:.2f} %)"
    )
    print(
        f"wake-up jitter: median {report['jitter_median_us']:.1f} us, p99 {report['jitter_p99_us']:.1f} us, "
        f"max {report['jitter_max_us']:.1f} us"
    )
    print(f"step(): mean {report['step_mean_us']:.1f} us, worst {report['step_worst_us']:.1f} us")
    print(f"tracking RMSE: {report['tracking_rmse_rad']:.6f} rad")
    print(f"machine: load average {report['load_average_1min']:.1f} (1 min) on {report['cores']} cores")


if __name__ == "__main__":
    main()
