"""The exported controller against Python's step API: ``python benchmarks/deploy.py [--calls N] [--quick]``.

Prints a table and writes ``benchmarks/results_deploy.json``. On Panda (panda_payload.yaml's
controller under test: Slotine–Li, gradient law, payload-only; 1 kHz):

* **step latency**, alternated in one run: ``--calls`` (default 10⁶) calls of the C++ step
  (``adaptrack_step``, timed call by call with ``clock_gettime`` inside a C++ loop over the
  states of a real run: ``bench_step`` below, compiled beside the package), and as many calls of
  Python's :meth:`StepController.step` (timed call by call with ``perf_counter_ns``), in blocks
  of 10⁵ that alternate C++ / Python; also the library called from Python through ctypes
  (:func:`adaptrack.deploy.load`). Median, p99, p99.9 and worst per side;
* **the export's build**: ``adaptrack export`` then the package's compile (the same command as
  its Makefile) under ``/usr/bin/time``: CPU seconds (user + system) and the compiler's peak RSS,
  against the targets 60 s and 1 GB; and the native engine's bridge (adaptrack.engines.native) the same
  way, in a fresh cache.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

BENCH = r"""
#include <time.h>
#include "adaptrack_controller.h"
extern "C" long bench_step(adaptrack_controller *c, const double *states, long rows, long calls, double period,
                           double *ns) {
  const int nv = adaptrack_nv(c);
  double tau[64];
  long errors = 0;
  timespec a, b;
  for (long k = 0; k < calls; ++k) {
    const double *row = states + 2 * nv * (k % rows);
    clock_gettime(CLOCK_MONOTONIC, &a);
    const int status = adaptrack_step(c, (k % rows) * period, row, row + nv, tau);
    clock_gettime(CLOCK_MONOTONIC, &b);
    ns[k] = 1e9 * (b.tv_sec - a.tv_sec) + (b.tv_nsec - a.tv_nsec);
    if (status & ADAPTRACK_ERROR) ++errors;
  }
  return errors;
}
"""


def stats(ns: np.ndarray) -> dict:
    """Median, p99, p99.9, worst [us] of per-call times [ns]."""
    us = np.asarray(ns) * 1e-3
    return {
        "calls": int(us.size),
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "p999_us": float(np.percentile(us, 99.9)),
        "worst_us": float(us.max()),
    }


def timed(command: list[str], env=None) -> dict:
    """CPU [s] (user + system), peak RSS [MB] and wall [s] of ``command`` under /usr/bin/time."""
    with tempfile.NamedTemporaryFile("r", suffix=".txt") as out:
        subprocess.run(
            ["/usr/bin/time", "-f", "%U %S %M %e", "-o", out.name, *command], check=True, capture_output=True, env=env
        )
        user, system, peak, wall = out.read().split()[-4:]
    return {"cpu_s": float(user) + float(system), "peak_mb": float(peak) / 1024.0, "wall_s": float(wall)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=1_000_000)
    parser.add_argument("--quick", action="store_true", help="10^5 calls")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results_deploy.json")
    args = parser.parse_args()
    calls = 100_000 if args.quick else args.calls
    block = min(100_000, calls)

    from adaptrack.bundled import resolve_scenario
    from adaptrack.deploy import export_prepared, load
    from adaptrack.deploy.compiler import command
    from adaptrack.engines.native import toolchain
    from adaptrack.scenario.files import load_scenario
    from adaptrack.scenario.runner import prepare

    work = Path(tempfile.mkdtemp(prefix="adaptrack_deploy_bench_"))
    prep = prepare(load_scenario(resolve_scenario("panda_payload"), ["simulation.duration=2.0"]), work / "out")
    folder = export_prepared(prep, work / "panda")
    (folder / "build").mkdir()
    build_cost = timed(command(folder, folder / "build" / "libadaptrack_controller.so"))
    library = folder / "build" / "libadaptrack_controller.so"
    env = dict(os.environ, ADAPTRACK_CACHE=str(work / "cache"))
    native_cost = timed([sys.executable, "-m", "adaptrack", "native", "--build"], env=env)
    chain = toolchain()
    (work / "bench.cpp").write_text(BENCH)
    bench_lib = work / "libbench.so"
    subprocess.run(
        [
            chain.compiler,
            "-O2",
            "-shared",
            "-fPIC",
            f"-I{folder / 'include'}",
            str(work / "bench.cpp"),
            "-o",
            str(bench_lib),
            str(library),
            f"-Wl,-rpath,{library.parent}",
        ],
        check=True,
    )

    result = prep.simulations[0].run()
    states = np.ascontiguousarray(np.hstack([np.asarray(result.q), np.asarray(result.dq)]))
    rows, nv = states.shape[0], prep.robot.nv
    deployed = load(folder)
    bench = ctypes.CDLL(str(bench_lib))
    dp = ctypes.POINTER(ctypes.c_double)
    bench.bench_step.restype = ctypes.c_long
    bench.bench_step.argtypes = [ctypes.c_void_p, dp, ctypes.c_long, ctypes.c_long, ctypes.c_double, dp]
    py = prep.controllers[0].stepper(prep.trajectory, 1000.0, timing=False)
    cpp_ns, py_ns, ctypes_ns = [], [], []
    errors = 0
    done = 0
    clock = time.perf_counter_ns
    while done < calls:
        n = min(block, calls - done)
        buffer = np.empty(n)
        errors += bench.bench_step(
            deployed._handle, states.ctypes.data_as(dp), rows, n, 1e-3, buffer.ctypes.data_as(dp)
        )
        cpp_ns.append(buffer)
        times = np.empty(n)
        for k in range(n):
            i = (done + k) % rows
            q, dq = states[i, :nv], states[i, nv:]
            started = clock()
            py.step(i * 1e-3, q, dq)
            times[k] = clock() - started
        py_ns.append(times)
        times = np.empty(min(n, 20_000))
        for k in range(times.size):
            i = (done + k) % rows
            started = clock()
            deployed.step(i * 1e-3, states[i, :nv], states[i, nv:])
            times[k] = clock() - started
        ctypes_ns.append(times)
        done += n
    load_avg = os.getloadavg()
    out = {
        "robot": "panda",
        "scenario": "panda_payload",
        "controller": prep.controllers[0].name,
        "cpp_step": stats(np.concatenate(cpp_ns)),
        "python_step": stats(np.concatenate(py_ns)),
        "library_from_python_ctypes": stats(np.concatenate(ctypes_ns)),
        "cpp_errors": int(errors),
        "export_build": build_cost,
        "native_build": native_cost,
        "targets": {"cpu_s": 60.0, "peak_mb": 1000.0},
        "load_average": load_avg,
        "cpus": os.cpu_count(),
        "alternated_blocks": int(np.ceil(calls / block)),
    }
    args.out.write_text(json.dumps(out, indent=2) + "\n")
    print(f"Panda step, {calls} calls each, alternated in blocks of {block} (load average {load_avg[0]:.2f}):")
    print(f"{'':28} {'median':>9} {'p99':>9} {'p99.9':>9} {'worst':>10}  [us]")
    for label, key in (
        ("C++ adaptrack_step", "cpp_step"),
        ("Python StepController.step", "python_step"),
        ("library via ctypes", "library_from_python_ctypes"),
    ):
        s = out[key]
        print(f"{label:28} {s['median_us']:9.2f} {s['p99_us']:9.2f} {s['p999_us']:9.2f} {s['worst_us']:10.1f}")
    for label, key in (("export build", "export_build"), ("native bridge build", "native_build")):
        c = out[key]
        print(
            f"{label}: {c['cpu_s']:.1f} s CPU, {c['peak_mb']:.0f} MB peak, {c['wall_s']:.1f} s wall "
            f"(targets 60 s, 1000 MB)"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
