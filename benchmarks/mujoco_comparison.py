"""The Pinocchio plant against MuJoCo on every bundled payload scenario: RMSE per payload phase.

For each scenario with payloads, five plants, each with the scenario's adaptive controller and
two baselines on the nominal (payload-free) model: ``computed_torque`` (inverse dynamics + PD,
gains matched to Λ, K_D) and ``fixed_model`` (Slotine–Li with the adaptation off):

* ``pinocchio``: the scenario as written (continuous control, RK4 at ``dt``);
* ``pinocchio 1 kHz``: the same plant, the controller sampled at 1 kHz (zero-order hold);
* ``mujoco 1 ms`` / ``mujoco 0.5 ms``: MuJoCo implicitfast at that timestep, 1 kHz control;
* ``mujoco rk4 1 ms``: MuJoCo's RK4 at 1 ms, 1 kHz control (the integrator of the Pinocchio
  plant, in the other engine).

Writes ``benchmarks/mujoco_comparison.json`` and prints the Markdown table of docs/mujoco.md::

    PYTHONPATH=src nice python3 benchmarks/mujoco_comparison.py
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ruamel.yaml import YAML

from adaptrack.outputs.run_outputs import phase_table
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

REPO = Path(__file__).resolve().parents[1]
PLANTS = {
    "pinocchio": [],
    "pinocchio 1 kHz": ["simulation.mode=sampled", "simulation.control_rate=1000"],
    "mujoco 1 ms": ["plant.engine=mujoco", "plant.timestep=0.001"],
    "mujoco 0.5 ms": ["plant.engine=mujoco", "plant.timestep=0.0005"],
    "mujoco rk4 1 ms": ["plant.engine=mujoco", "plant.timestep=0.001", "plant.integrator=rk4"],
}
#: Both baselines on the nominal model, whatever the scenario compares; no diagnostics (not compared).
COMMON = ["compare=[computed_torque, fixed_model]", "outputs.diagnostics=false"]


def payload_scenarios() -> list[Path]:
    """Bundled scenarios with a payload and an adaptive controller."""
    out = []
    for path in sorted((REPO / "scenarios").glob("*.yaml")):
        data = YAML(typ="safe").load(path.read_text())
        if data.get("payloads") and data["controller"].get("type", "slotine_li") == "slotine_li":
            out.append(path)
    return out


def main(names: list[str]) -> None:
    rows = []
    scenarios = [p for p in payload_scenarios() if not names or p.stem in names]
    for path in scenarios:
        for plant, overrides in PLANTS.items():
            started = time.perf_counter()
            outcome = prepare(load_scenario(path, overrides + COMMON)).execute()
            for controller, result in outcome.results.items():
                for i, phase in enumerate(phase_table(outcome, result)):
                    rows.append(
                        {
                            "scenario": path.stem,
                            "plant": plant,
                            "controller": controller,
                            "phase": i,
                            "t_start": phase["t_start"],
                            "t_end": phase["t_end"],
                            "rmse": phase["rmse"],
                            "rmse_last2": phase["rmse_last2"],
                            "completed": result.completed,
                        }
                    )
            print(f"{path.stem:22s} {plant:16s} {time.perf_counter() - started:6.1f} s", file=sys.stderr)
    out = REPO / "benchmarks" / "mujoco_comparison.json"
    out.write_text(
        json.dumps({"rows": rows, "command": "PYTHONPATH=src python3 benchmarks/mujoco_comparison.py"}, indent=1)
    )
    print(table(rows))


def table(rows: list[dict]) -> str:
    """RMSE over each phase's last 2 s [mrad], adaptive / computed torque / fixed model, one line per phase."""
    plants = list(PLANTS)
    lines = ["| scenario | phase [s] | " + " | ".join(plants) + " |", "|---|---|" + "---|" * len(plants)]
    keys = sorted({(r["scenario"], r["phase"]) for r in rows})
    for scenario, phase in keys:
        cells = []
        span = None
        for plant in plants:
            get = {
                r["controller"]: r
                for r in rows
                if r["scenario"] == scenario and r["phase"] == phase and r["plant"] == plant
            }
            span = span or get["slotine_li"]
            cells.append(
                " / ".join(
                    f"{1e3 * get[c]['rmse_last2']:.2f}" for c in ("slotine_li", "computed_torque", "fixed_model")
                )
            )
        lines.append(f"| {scenario} | {span['t_start']:g}–{span['t_end']:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    main(sys.argv[1:])
