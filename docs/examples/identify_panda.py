"""The identification example, the whole way: excite, log, identify, then control with the result.

    PYTHONPATH=src python3 docs/examples/identify_panda.py [--out out/identify_panda] [--duration 20]

1. **Excite and log**: ``adaptrack run scenarios/panda_identify_excite.yaml``: a Panda carrying
   a 2 kg tool its URDF does not know, Coulomb friction, sensor noise and 2 % torque noise,
   computed torque (nominal model) along a Fourier excitation; ``trajectory.csv`` is the log.
2. **Identify**: ``adaptrack identify trajectory.csv --robot panda --payload-only panda_hand_tcp
   --estimator consistent --columns tau=tau_cmd_{joint}``: the ten parameters of the tool (and
   the joints' viscous and Coulomb friction) from the *commanded* torque, which is what a
   real arm logs (the plant applied it times 1 + 0.02 ξ).
3. **Computed torque** on a motion it was not identified on (the sines of panda_payload), on
   the nominal, the identified and the true model (``model: {identified: identification.json}``).
4. **Adaptive control** (payload-only Slotine–Li) started from the nominal, the identified
   (``initial_estimates: {from: identification.json}``) and the true payload.

Prints the identified tool against the truth and the RMS tracking errors, and writes them to
``<out>/example.json``. docs/identification.md quotes its numbers.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from ruamel.yaml import YAML

from adaptrack.cli.main import main

REPO = Path(__file__).resolve().parents[2]
EXCITE = REPO / "scenarios" / "panda_identify_excite.yaml"


def _run(args: list[str]) -> None:
    code = main(args)
    if code != 0:
        raise SystemExit(f"`adaptrack {' '.join(args)}` exited {code}")


def _rmse(csv: Path, start: float, stop: float) -> float:
    """RMS joint error [rad] over ``start <= t < stop``."""
    table = np.genfromtxt(csv, delimiter=",", names=True)
    rows = (table["time"] >= start) & (table["time"] < stop)
    errors = np.column_stack([table[n][rows] for n in table.dtype.names if n.startswith("e_")])
    return float(np.sqrt(np.mean(errors**2)))


def main_example(out: Path, duration: float) -> dict:
    """Steps 1 to 4; returns the figures."""
    yaml = YAML()
    excite = yaml.load(EXCITE.read_text())
    # 1. excite and log
    _run(["run", str(EXCITE), "--out", str(out / "excite"), "--no-plots", "--quiet"])
    log = out / "excite" / "trajectory.csv"
    # 2. identify the tool (and the joints' friction) from the commanded torque
    ident = out / "identified"
    _run(
        [
            "identify",
            str(log),
            "--robot",
            "panda",
            "--payload-only",
            "panda_hand_tcp",
            "--estimator",
            "consistent",
            "--columns",
            "tau=tau_cmd_{joint}",
            "--friction",
            "viscous,coulomb",
            "--coulomb-smoothing",
            "0.1",
            "--out",
            str(ident),
        ]
    )
    identification = json.loads((ident / "identification.json").read_text())
    payload = identification["payload"]
    truth = excite["payloads"][0]
    figures = {
        "identified": {"mass_kg": payload["mass"], "com_m": payload["com"], "inertia_com_kgm2": payload["inertia_com"]},
        "truth": {"mass_kg": truth["mass"], "com_m": list(truth["com"])},
        "relative_error": identification["relative_error"],
    }
    base = {key: excite[key] for key in ("robot", "payloads", "plant", "seed")}
    base["trajectory"] = {
        "type": "sines",
        "offsets": [0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8],
        "sines": [
            [{"amplitude": a, "omega": w, "phase": p}]
            for a, w, p in [
                (0.5, 0.9, 0.0),
                (0.4, 1.1, 0.5),
                (0.4, 0.7, 1.0),
                (0.4, 1.3, 1.5),
                (0.5, 1.0, 2.0),
                (0.4, 1.2, 2.5),
                (0.5, 1.5, 3.0),
            ]
        ],
    }
    base["simulation"] = {"dt": 1e-3, "duration": duration}
    base["outputs"] = {"plots": []}
    json_path = str((ident / "identification.json").resolve())
    # 3. computed torque on the nominal, identified and true models
    ct_gains = {"Lambda": 10.0, "K_D": 1.0, "K_p": 100.0, "K_v": 20.0}
    ct = dict(
        base,
        name="panda_identify_computed_torque",
        controller={"type": "computed_torque", "gains": ct_gains, "model": {"identified": json_path}},
        compare=[
            {"type": "computed_torque", "name": "ct_nominal", "gains": {"K_p": 100.0, "K_v": 20.0}},
            {"type": "computed_torque", "name": "ct_true", "model": "true", "gains": {"K_p": 100.0, "K_v": 20.0}},
        ],
    )
    path = out / "computed_torque.yaml"
    with open(path, "w") as handle:
        yaml.dump(ct, handle)
    _run(["run", str(path), "--out", str(out / "computed_torque"), "--no-plots", "--quiet"])
    folder = out / "computed_torque"
    figures["computed_torque_rmse_rad"] = {
        "nominal": _rmse(folder / "trajectory_ct_nominal.csv", 0.0, duration),
        "identified": _rmse(folder / "trajectory.csv", 0.0, duration),
        "true": _rmse(folder / "trajectory_ct_true.csv", 0.0, duration),
    }
    # 4. adaptive control started from each
    adaptive = {}
    for label, extra in (
        ("nominal", {}),
        ("identified", {"initial_estimates": {"from": json_path}}),
        ("true", {"model": "true"}),
    ):
        controller = {
            "type": "slotine_li",
            "gains": {"Lambda": 8.0, "K_D": {"bandwidth": 20.0}},
            "parameterization": {"kind": "payload_only"},
            "adaptation": {"law": "gradient", "gamma": {"mass": 20.0, "first_moment": 2.0, "inertia": 0.05}},
            **extra,
        }
        scenario = dict(base, name=f"panda_identify_adaptive_{label}", controller=controller)
        path = out / f"adaptive_{label}.yaml"
        with open(path, "w") as handle:
            yaml.dump(scenario, handle)
        _run(["run", str(path), "--out", str(out / f"adaptive_{label}"), "--no-plots", "--quiet"])
        csv = out / f"adaptive_{label}" / "trajectory.csv"
        adaptive[label] = {"first_2s": _rmse(csv, 0.0, 2.0), "whole_run": _rmse(csv, 0.0, duration)}
    figures["adaptive_rmse_rad"] = adaptive
    (out / "example.json").write_text(json.dumps(figures, indent=1) + "\n")
    return figures


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/identify_panda"))
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of each control run (default 20)")
    options = parser.parse_args()
    print(json.dumps(main_example(options.out, options.duration), indent=1))
