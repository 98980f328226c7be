"""Time of one ``StepController.step(t, q, dq)`` call: Panda, payload-only Slotine–Li (panda_payload).

The states fed to ``step`` are those of a real closed loop (a 2 s MuJoCo run of the scenario,
replayed), so the controller's work is what a robot loop sees. Each call is timed alone with
``perf_counter``; reported: median, p99 and worst over the calls after a warm-up, for the
compiled controller (the default) and the NumPy reference (``jit=False``), and for the
computed-torque and fixed-model baselines. Target: median <= 30 us for the adaptive Panda controller.

    PYTHONPATH=src nice python3 benchmarks/step_api.py [calls]
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from adaptrack.control import SlotineLi
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

REPO = Path(__file__).resolve().parents[1]


def time_calls(ctrl, times, qs, dqs, calls: int) -> np.ndarray:
    """Per-call seconds of ``ctrl.step`` over ``calls`` calls, cycling through the logged states."""
    ctrl.reset()
    for k in range(200):  # warm-up: kernels loaded, caches hot
        ctrl.step(times[k], qs[k], dqs[k])
    ctrl.reset()
    out = np.empty(calls)
    clock, n = time.perf_counter, len(times)
    for i in range(calls):
        k = i % n
        started = clock()
        ctrl.step(times[k], qs[k], dqs[k])
        out[i] = clock() - started
    return out


def main(calls: int = 20000) -> dict:
    overrides = ["plant.engine=mujoco", "simulation.duration=2.0", "compare=[computed_torque, fixed_model]"]
    prepared = prepare(load_scenario(REPO / "scenarios" / "panda_payload.yaml", overrides))
    result = prepared.simulations[0].run()
    times, qs, dqs = result.time, result.q, result.dq
    rows = {}
    for controller in prepared.controllers:
        # The adaptive controller has two implementations (compiled kernels, NumPy reference); the
        # baselines' step path is one NumPy implementation.
        variants = [("compiled", True), ("numpy", False)] if isinstance(controller, SlotineLi) else [("numpy", None)]
        for label, jit in variants:
            if jit is not None:
                controller.jit = jit
            ctrl = controller.stepper(prepared.trajectory, 1000.0, timing=False)
            seconds = time_calls(ctrl, times, qs, dqs, calls)
            rows[f"{controller.name} ({label})"] = {
                "median_us": float(np.median(seconds) * 1e6),
                "p99_us": float(np.percentile(seconds, 99) * 1e6),
                "worst_us": float(seconds.max() * 1e6),
                "calls": calls,
            }
            print(
                f"{controller.name:16s} {label:9s} median {rows[f'{controller.name} ({label})']['median_us']:7.1f} us"
                f"  p99 {rows[f'{controller.name} ({label})']['p99_us']:7.1f} us"
                f"  worst {rows[f'{controller.name} ({label})']['worst_us']:9.1f} us"
            )
    report = {
        "robot": "panda",
        "scenario": "panda_payload",
        "rows": rows,
        "target_median_us": 30.0,
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
        },
        "command": "PYTHONPATH=src nice python3 benchmarks/step_api.py",
    }
    (REPO / "benchmarks" / "step_api.json").write_text(json.dumps(report, indent=1))
    return report


def markdown(report: dict) -> str:
    """The docs table of a report (docs/mujoco.md is checked against it)."""
    lines = ["| controller (Panda, 7 DOF) | median [us] | p99 [us] | worst [us] | calls |", "|---|---|---|---|---|"]
    for name, row in report["rows"].items():
        lines.append(
            f"| {name} | {row['median_us']:.1f} | {row['p99_us']:.1f} | {row['worst_us']:.0f} | {row['calls']} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(main(int(sys.argv[1]) if len(sys.argv) > 1 else 20000)))
