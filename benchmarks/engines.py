"""The engines side by side (docs/architecture.md): first-step latency, install size, lines of code.

``python benchmarks/engines.py [--reps 5]`` prints a table and writes ``benchmarks/engines.json``.

* **First-step latency**: a fresh process (``python -c``) that imports adaptrack, prepares
  ``panda_payload.yaml`` and runs one step (``simulation.duration`` = ``dt``) on the named
  engine; the wall time from the interpreter's start to the end of that step, median of
  ``--reps`` processes, the engines interleaved. It holds what a first run pays before its
  loop is at speed: imports and loading the bridge (``native``).
* **Install size**: the bytes on disk of what each engine needs beyond the reference (the
  bridge library; Eigen's headers, cmeel-eigen, to build it).
* **Lines of code** of each engine's own modules (non-blank lines).

The step/floor ratios are benchmarks/bench.py's (``step`` in results.json).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SRC = ROOT / "src" / "adaptrack"

FIRST_STEP = (
    "import time, sys; t0 = float(sys.argv[1]); "
    "from adaptrack.scenario.runner import prepare; from adaptrack.scenario.files import load_scenario; "
    "p = prepare(load_scenario(sys.argv[2], ['compare=[]', 'simulation.duration=0.001', "
    "'outputs.diagnostics=false'])); s = p.simulations[0]; s.engine = sys.argv[3]; s.lyapunov = False; "
    "s.run(); print(time.time() - t0)"
)

#: Each engine's own modules (the reference engine's are shared by all: they are the loop's contract).
MODULES = {
    "reference": ["engines/reference.py", "engines/base.py", "engines/plant.py", "engines/registry.py"],
    "native": [
        "engines/native_.py",
        "engines/native.py",
        "engines/native_bridge.py",
        "engines/_native.cpp",
        "engines/compiled.py",
        "engines/compiled_laws.py",
        "engines/compiled_layout.py",
        "engines/compiled_runs.py",
        "engines/scalar.py",
        "cpp/adaptrack/controller.hpp",
        "cpp/adaptrack/laws.hpp",
        "cpp/adaptrack/general_loop.hpp",
        "cpp/adaptrack/pinocchio_calls.hpp",
    ],
}


def first_step(engine: str, scenario: Path) -> float:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    started = time.time()
    done = subprocess.run(
        [sys.executable, "-c", FIRST_STEP, repr(started), str(scenario), engine],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=600,
    )
    if done.returncode != 0:
        raise RuntimeError(done.stderr)
    return float(done.stdout.split()[-1])


def distribution_bytes(name: str) -> int:
    dist = importlib.metadata.distribution(name)
    total = 0
    for entry in dist.files or []:
        path = Path(str(dist.locate_file(entry)))
        if path.is_file():
            total += path.stat().st_size
    return total


def lines(paths) -> int:
    return sum(sum(1 for line in (SRC / p).read_text().splitlines() if line.strip()) for p in paths)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5)
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT / "src"))
    from adaptrack.engines import native

    bridge = native.bridge()
    engines = ["reference"] + (["native"] if bridge is not None else [])
    scenario = ROOT / "scenarios" / "panda_payload.yaml"
    for engine in engines:  # warm the file caches once, not timed
        first_step(engine, scenario)
    times: dict[str, list[float]] = {e: [] for e in engines}
    for _ in range(args.reps):
        for engine in engines:  # interleaved
            times[engine].append(first_step(engine, scenario))
    out = {
        "first_step_s": {e: statistics.median(t) for e, t in times.items()},
        "first_step_all_s": times,
        "install_bytes": {
            "cmeel-eigen": distribution_bytes("cmeel-eigen"),
            "bridge": bridge.path.stat().st_size if bridge is not None else None,
        },
        "lines": {e: lines(m) for e, m in MODULES.items()},
        "reps": args.reps,
        "what": "first step: fresh process, import + prepare panda_payload + one 1 ms step; median of reps",
        "machine": {"cpus": os.cpu_count(), "shared": True},
    }
    (HERE / "engines.json").write_text(json.dumps(out, indent=2) + "\n")
    for e in engines:
        print(f"first step, {e:<9}: {out['first_step_s'][e]:.2f} s")
    print(
        f"install: cmeel-eigen {out['install_bytes']['cmeel-eigen'] / 2**20:.1f} MiB, "
        f"bridge {(out['install_bytes']['bridge'] or 0) / 2**10:.0f} KiB"
    )
    print("lines: " + ", ".join(f"{e} {n}" for e, n in out["lines"].items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
