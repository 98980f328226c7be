"""Peak memory against simulated duration: Panda (panda_payload, no baseline, no plots).

Each duration runs ``adaptrack run panda_payload`` (``compare: []``, ``--no-plots``) in a
fresh process and reads that process's own peak resident set size from ``os.wait4`` (the
kernel's ``ru_maxrss``, in KiB on Linux), so one run cannot inherit another's peak. The
durations are run in one sequence (the machine may be shared: the ratios of one sequence are
what counts). The result goes into ``benchmarks/results.json`` under ``memory``:

* ``peak_rss_mib``: per duration [s], the peak RSS [MiB];
* ``ratio_200_20``: peak at 200 s over peak at 20 s (target <= 1.5);
* ``growth_bytes_per_sample``: the least-squares slope of peak RSS against the number of
  samples (1 ms step) [bytes per sample] (target <= 1024);
* ``load_average``: the 1-minute load average before the first and after the last run.

``--variant plots`` runs the same with the PNG plots and report.html on, ``--variant
computed_torque`` with the computed-torque baseline (``compare: [computed_torque]``); those go
under ``memory.variants`` (reported, no target of their own).

Usage: ``python benchmarks/memory.py [--durations 20 50 100 200] [--variant bare|plots|computed_torque] [--no-write]``.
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

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


VARIANTS = {
    "bare": (["--no-plots"], "compare=[]", "panda_payload, compare: [], --no-plots, dt = 1 ms"),
    "plots": (["--plots"], "compare=[]", "panda_payload, compare: [], plots and report.html on, dt = 1 ms"),
    "computed_torque": (
        ["--no-plots"],
        "compare=[computed_torque]",
        "panda_payload, compare: [computed_torque], --no-plots, dt = 1 ms",
    ),
}


def peak_rss(duration: float, out: Path, variant: str = "bare") -> tuple[float, float]:
    """Peak RSS [MiB] and wall time [s] of one Panda run of ``duration`` seconds."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "src") + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    flags, compare, _ = VARIANTS[variant]
    args = [
        sys.executable,
        "-m",
        "adaptrack",
        "run",
        str(ROOT / "scenarios" / "panda_payload.yaml"),
        "--out",
        str(out),
        *flags,
        "--quiet",
        "--set",
        compare,
        "--set",
        f"simulation.duration={duration}",
    ]
    started = time.perf_counter()
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - started
    stderr = proc.stderr.read().decode()
    proc.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"run of {duration} s failed: {stderr}")
    return usage.ru_maxrss / 1024.0, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[20.0, 50.0, 100.0, 200.0])
    parser.add_argument("--variant", choices=sorted(VARIANTS), default="bare")
    parser.add_argument("--no-write", action="store_true", help="print only; do not update results.json")
    args = parser.parse_args()
    peaks, walls = {}, {}
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="adaptrack-memory-") as tmp:
        for duration in args.durations:
            peaks[duration], walls[duration] = peak_rss(duration, Path(tmp) / f"run{duration:g}", args.variant)
            print(f"{duration:7g} s: peak RSS {peaks[duration]:8.1f} MiB   ({walls[duration]:.1f} s wall)", flush=True)
    samples = np.array([round(d / 1e-3) + 1 for d in args.durations], float)
    rss_bytes = np.array([peaks[d] * 2**20 for d in args.durations])
    slope = float(np.polyfit(samples, rss_bytes, 1)[0]) if len(samples) > 1 else float("nan")
    entry = {
        "scenario": VARIANTS[args.variant][2],
        "peak_rss_mib": {f"{d:g}": round(peaks[d], 1) for d in args.durations},
        "wall_time_s": {f"{d:g}": round(walls[d], 1) for d in args.durations},
        "growth_bytes_per_sample": round(slope, 1),
        "targets": {"ratio_200_20": 1.5, "growth_bytes_per_sample": 1024},
        "measured": time.strftime("%Y-%m-%d %H:%M"),
        "load_average": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "python": platform.python_version(),
    }
    if 20.0 in peaks and 200.0 in peaks:
        entry["ratio_200_20"] = round(peaks[200.0] / peaks[20.0], 3)
    print(json.dumps(entry, indent=2))
    if not args.no_write:
        path = HERE / "results.json"
        results = json.loads(path.read_text()) if path.exists() else {}
        if args.variant == "bare":
            variants = results.get("memory", {}).get("variants", {})
            results["memory"] = {**entry, **({"variants": variants} if variants else {})}
        else:
            results.setdefault("memory", {}).setdefault("variants", {})[args.variant] = entry
        path.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {path} (memory{'' if args.variant == 'bare' else ', variant ' + args.variant})")


if __name__ == "__main__":
    main()
