"""Compare the update laws on the bundled scenarios and write ``docs/adaptation-laws.md``.

Usage (from the repository root)::

    python benchmarks/adaptation_laws.py            # all comparisons (~3-6 min on a laptop core)
    python benchmarks/adaptation_laws.py --quick    # the 200 s noise runs shortened to 60 s
    python benchmarks/adaptation_laws.py --out other.md

Every row is one closed-loop run of a bundled scenario, with the law (and its options) switched
by ``--set``-style overrides, so each row can be reproduced with ``adaptrack run <scenario>
--set ...``. Columns:

* **t(1 %)**: first time after which the identifiable parameter error
  ``‖V_rᵀ(φ̂ − φ)‖ / ‖V_rᵀφ‖`` stays below 1 % (V_r: row space of the regressor stacked along the
  desired motion, :mod:`adaptrack.control.laws.metrics`); ``—`` if never within the run;
* **id. error end**: that error at the end of the run;
* **RMSE**: tracking RMSE over the run [rad];
* **min λ(J)**: the smallest eigenvalue of the adapted bodies' pseudo-inertias over the whole run
  (negative: the estimate is not a physical rigid body at some time) and the fraction of samples
  where it is ≤ 0;
* **max ‖φ̂‖**: the largest norm of the estimate vector over the run (drift);
* **V non-increasing**: the law's own Lyapunov function (logged when the truth is representable
  and the plant ideal) never increased by more than 1e-8 V(0).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from adaptrack.control.laws import body_groups  # noqa: E402
from adaptrack.control.laws.metrics import identifiable_basis, identifiable_error, settling_time  # noqa: E402
from adaptrack.errors import InvalidParameter, SimulationDiverged  # noqa: E402
from adaptrack.model import physical  # noqa: E402
from adaptrack.scenario.files import load_scenario  # noqa: E402
from adaptrack.scenario.runner import prepare  # noqa: E402

SC = ROOT / "scenarios"

#: (group title, scenario, [(label, overrides)])
COMPARISONS = [
    (
        "Two-link arm, ideal plant, full parameterization (22 parameters), 10 s",
        "two_link_composite.yaml",
        [
            (
                "gradient",
                ["controller.adaptation.law=gradient", "controller.adaptation.composite=null"],
            ),
            ("composite (R = 100, λ_f = 10)", []),
            (
                "composite + forgetting (λ₀ = 0.5, k₀ = 3.8 ≈ 1.2‖Γ‖_F)",
                [
                    "controller.adaptation.composite.forgetting=0.5",
                    "controller.adaptation.composite.gain_bound=3.8",
                ],
            ),
            (
                "physically consistent (γ = 2)",
                [
                    "controller.adaptation.law=physically_consistent",
                    "controller.adaptation.composite=null",
                    "controller.adaptation.gamma=2.0",
                ],
            ),
            (
                "gradient + physical projection (ε = 1e-5)",
                [
                    "controller.adaptation.law=gradient",
                    "controller.adaptation.composite=null",
                    "controller.adaptation.robust={projection: {physical_floor: 1.0e-5, physical_layer: 1.0e-3}}",
                ],
            ),
        ],
    ),
    (
        "Panda with an unknown 2 kg box, payload-only (10 parameters), ideal plant, 8 s",
        "panda_payload.yaml",
        [
            ("gradient", ["simulation.duration=8.0", "compare=[]"]),
            (
                "composite (R = 100, λ_f = 10)",
                [
                    "simulation.duration=8.0",
                    "compare=[]",
                    "controller.adaptation.law=composite",
                    "controller.adaptation.composite={filter_bandwidth: 10.0, weight: 100.0}",
                ],
            ),
            (
                "physically consistent (γ = 1)",
                [
                    "simulation.duration=8.0",
                    "compare=[]",
                    "controller.adaptation.law=physically_consistent",
                    "controller.adaptation.gamma=1.0",
                ],
            ),
        ],
    ),
    (
        "Panda + small dense 0.3 kg ball, starts 0.45 rad off, 5 % torque noise, saturation, 8 s",
        "panda_physically_consistent.yaml",
        [
            (
                "gradient (saturation aware)",
                [
                    "controller.adaptation.law=gradient",
                    "controller.adaptation.gamma={mass: 20.0, first_moment: 2.0, inertia: 0.2}",
                ],
            ),
            ("physically consistent (saturation aware)", []),
            ("physically consistent, not saturation aware", ["controller.saturation_aware=false"]),
        ],
    ),
    (
        "Two-link arm, sensor noise (2 mrad, 0.1 rad/s), {duration} s",
        "two_link_robust.yaml",
        [
            ("gradient", ["controller.adaptation.robust=null"]),
            ("gradient + σ-modification (σ = 0.3)", []),
            ("gradient + dead-zone (‖s‖ ≤ 0.3)", ["controller.adaptation.robust={deadzone: 0.3}"]),
        ],
    ),
]


def run_one(scenario: Path, overrides: list[str]) -> dict:
    prep = prepare(load_scenario(scenario, overrides))
    sim, ctrl = prep.simulations[0], prep.controllers[0]
    started = time.perf_counter()
    try:
        result = sim.run()
        diverged = None
    except SimulationDiverged as exc:
        result, diverged = exc.result, f"diverged at {exc.time:.2f} s"
    wall = time.perf_counter() - started
    param = ctrl.parameterization
    basis = identifiable_basis(prep.robot.model, param, prep.trajectory, np.arange(0.0, 20.0, 0.05))
    err = identifiable_error(result.theta_hat, result.theta_true, basis)
    try:
        index = body_groups(param)[1]
        lam = np.atleast_2d(physical.min_eigenvalue(result.theta_hat[:, index]).reshape(len(result.time), -1))
        lam_min, lam_frac = float(lam.min()), float(np.mean(np.any(lam <= 0, axis=1)))
    except InvalidParameter:
        lam_min = lam_frac = float("nan")
    V = result.V
    ideal = not (sim.saturation or sim.sensor_noise is not None or sim.torque_noise > 0)
    monotone = "n/a" if not ideal else None if V is None else bool(np.max(np.diff(V)) <= 1e-8 * V[0])
    return {
        "t1": settling_time(result.time, err, 0.01),
        "err_end": float(err[-1]),
        "rmse": result.metrics().rmse,
        "lam_min": lam_min,
        "lam_frac": lam_frac,
        "norm_max": float(np.max(np.linalg.norm(result.theta_hat, axis=1))),
        "norm_start": float(np.linalg.norm(result.theta_hat[0])),
        "monotone": monotone,
        "wall": wall,
        "duration": float(result.time[-1]),
        "diverged": diverged,
        "rank": basis.shape[1],
        "p": param.size,
    }


def fmt_row(label: str, r: dict) -> str:
    t1 = "—" if not np.isfinite(r["t1"]) else f"{r['t1']:.2f} s"
    lam = "n/a" if not np.isfinite(r["lam_min"]) else f"{r['lam_min']:.3g} ({r['lam_frac']:.0%} ≤ 0)"
    mono = {None: "not logged", True: "yes", False: "no", "n/a": "n/a (noisy / saturated)"}[r["monotone"]]
    status = r["diverged"] or "ok"
    return (
        f"| {label} | {t1} | {r['err_end']:.2%} | {r['rmse']:.5f} | {lam} | {r['norm_max']:.3f} "
        f"(start {r['norm_start']:.3f}) | {mono} | {r['wall']:.1f} s | {status} |"
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "docs" / "adaptation-laws.md"))
    parser.add_argument("--quick", action="store_true", help="shorten the 200 s noise runs to 60 s")
    args = parser.parse_args(argv)
    noise_duration = 60.0 if args.quick else 200.0
    lines = [
        "# Update laws compared",
        "",
        "Written by `python benchmarks/adaptation_laws.py` (do not edit by hand; rerun it). "
        f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}. Each row is one run of a bundled "
        "scenario with the law switched by `--set` overrides (listed under each table), so "
        "`adaptrack run scenarios/<file> --set ...` reproduces it.",
        "",
        "Laws: **gradient** `dφ̂/dt = −Γ Yᵀs`; **composite** `dφ̂/dt = −P (Yᵀs + WᵀR(Wφ̂ − τ_f))` with the "
        "least-squares gain `dP/dt = λP − PWᵀRWP`, `P(0) = Γ` (filtered momentum-form torque model, no "
        "acceleration); **physically consistent** `dθ̂_b/dt = −γ (∇²ψ(θ̂_b))⁻¹ (Yᵀs)_b`, ψ = −log det J "
        "(pseudo-inertia), viscous by the positive-keeping rule. See `docs/scenarios.md` "
        "(`controller.adaptation`) and the module docs of `adaptrack.control.laws`.",
        "",
        "Columns: **t(1 %)** first time after which the identifiable parameter error (projection on the row "
        "space of the regressor stacked along the desired motion) stays below 1 % (— : not within the run); "
        "**id. error end** that error at the end; **RMSE** tracking RMSE over the run; **min λ(J)** the "
        "smallest pseudo-inertia eigenvalue of the adapted bodies over the run (≤ 0: not a physical body) and "
        "the fraction of samples with some body non-physical; **max ‖φ̂‖** largest estimate norm (drift); "
        "**V ↓** the law's own Lyapunov function never increased (ideal plant only).",
        "",
    ]
    for title, scenario, variants in COMPARISONS:
        title = title.format(duration=f"{noise_duration:g}")
        extra = [f"simulation.duration={noise_duration}"] if scenario == "two_link_robust.yaml" else []
        lines += [
            f"## {title}",
            "",
            f"Scenario `scenarios/{scenario}`.",
            "",
            "| law | t(1 %) | id. error end | RMSE [rad] | min λ(J) | max ‖φ̂‖ | V ↓ | wall | status |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        notes, rank = [], None
        for label, overrides in variants:
            print(f"{scenario}: {label} ...", flush=True)
            r = run_one(SC / scenario, overrides + extra)
            rank = (r["rank"], r["p"])
            lines.append(fmt_row(label, r))
            notes.append(f"* {label}: `{' '.join('--set ' + repr(o) for o in overrides + extra) or '(as bundled)'}`")
            print("   ", lines[-1], flush=True)
        lines += [
            "",
            f"Identifiable directions: {rank[0]} of {rank[1]} adapted parameters.",
            "",
            "Overrides:",
            "",
            *notes,
            "",
        ]
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
