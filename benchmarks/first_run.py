"""The first run of a fresh installation against the later ones.

A fresh installation has no bytecode of adaptrack's sources and no native library. Each
repetition makes one: a copy of ``src/`` in a new temporary folder, run through ``PYTHONPATH``
with an empty ``ADAPTRACK_CACHE`` (so the first run builds the native engine, as after the quick
start's install), then runs the same command ``--later`` more times. With ``--venv`` it instead
creates a new virtualenv and installs the checkout into it (``pip install -e``) once, as the
quick start does, and times its runs (slower to set up: about two minutes here).

Reports per repetition the first run's wall and CPU time and the median of the later runs, the
ratio (the target is ≤ 1.5×, or the run says why: the progress line it prints before the native
engine is built), and the progress lines the first run printed. Writes benchmarks/first_run.json.

    python benchmarks/first_run.py [--reps 3] [--later 3] [--scenario panda_payload] [--venv]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(command: list[str], env: dict, cwd: Path) -> dict:
    """Wall and CPU seconds (user + system of the process and its children) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=cwd, timeout=1800)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    progress = [line for line in done.stderr.splitlines() if "building" in line or " built in " in line]
    return {"wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "progress_lines": progress}


def fresh_copy(work: Path) -> tuple[list[str], dict]:
    """A copy of src/ (no bytecode) and the environment that runs it."""
    shutil.copytree(ROOT / "src", work / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "_bundled"))
    for folder in ("robots", "scenarios"):  # the bundled data, found beside src/ as in a checkout
        shutil.copytree(ROOT / folder, work / folder)
    env = {
        **os.environ,
        "PYTHONPATH": str(work / "src"),
        "ADAPTRACK_CACHE": str(work / "adaptrack-cache"),
        "MPLBACKEND": "Agg",
    }
    return [sys.executable, "-m", "adaptrack"], env


def fresh_venv(work: Path) -> tuple[list[str], dict]:
    """A new virtualenv with a copy of the checkout installed into it, as the quick start does."""
    files = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout.split(b"\0")
    for name in filter(None, files):
        target = work / "checkout" / name.decode()
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name.decode(), target)
    subprocess.run([sys.executable, "-m", "venv", str(work / "venv")], check=True)
    python = work / "venv" / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(ADAPTRACK_CACHE=str(work / "adaptrack-cache"), MPLBACKEND="Agg")
    start = time.perf_counter()
    subprocess.run([str(python), "-m", "pip", "install", "-q", "-e", str(work / "checkout")], check=True, env=env)
    print(f"  installed in {time.perf_counter() - start:.1f} s", flush=True)
    return [str(work / "venv" / "bin" / "adaptrack")], env


def markdown(report: dict) -> str:
    """The table of benchmarks/README.md from a results dict."""
    load = report["machine"]
    lines = [
        f"`{report['command']}` ({report['mode']}; load average {load['load_average_start'][0]} at the start, "
        f"{load['load_average_end'][0]} at the end):",
        "",
        "| repetition | first run, wall / CPU [s] | later runs (median), wall / CPU [s] | first / later, wall | CPU |",
        "|---|---|---|---|---|",
    ]
    for k, row in enumerate(report["rows"], 1):
        lines.append(
            f"| {k} | {row['first']['wall_s']:.2f} / {row['first']['cpu_s']:.2f} | "
            f"{row['later_median_wall_s']:.2f} / {row['later_median_cpu_s']:.2f} | "
            f"{row['ratio_wall']:.2f}× | {row['ratio_cpu']:.2f}× |"
        )
    said = sorted({line for row in report["rows"] for line in row["first"]["progress_lines"]})
    lines += [
        "",
        f"Medians: {report['ratio_wall_median']:.2f}× wall, {report['ratio_cpu_median']:.2f}× CPU. "
        "What the first run said before it waited:",
        "",
    ] + [f"    {line}" for line in said]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--later", type=int, default=3)
    parser.add_argument("--scenario", default="panda_payload")
    parser.add_argument("--venv", action="store_true", help="a new virtualenv per repetition (pip install -e)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "first_run.json")
    parser.add_argument("--markdown", action="store_true", help="print the table of the results file, run nothing")
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(args.out.read_text())))
        return 0
    load = os.getloadavg()
    rows = []
    for rep in range(args.reps):
        with tempfile.TemporaryDirectory(prefix="adaptrack-first-run-") as tmp:
            work = Path(tmp)
            base, env = (fresh_venv if args.venv else fresh_copy)(work)
            command = [*base, "run", args.scenario, "--quiet"]
            runs = [timed([*command, "--out", str(work / f"out{k}")], env, work) for k in range(1 + args.later)]
        first, later = runs[0], runs[1:]
        row = {
            "first": first,
            "later": later,
            "later_median_wall_s": statistics.median(r["wall_s"] for r in later),
            "later_median_cpu_s": statistics.median(r["cpu_s"] for r in later),
        }
        row["ratio_wall"] = round(first["wall_s"] / row["later_median_wall_s"], 3)
        row["ratio_cpu"] = round(first["cpu_s"] / row["later_median_cpu_s"], 3)
        rows.append(row)
        print(
            f"rep {rep + 1}: first {first['wall_s']:.2f} s wall / {first['cpu_s']:.2f} s CPU, later (median of "
            f"{args.later}) {row['later_median_wall_s']:.2f} s / {row['later_median_cpu_s']:.2f} s: "
            f"{row['ratio_wall']:.2f}x wall, {row['ratio_cpu']:.2f}x CPU; said: {first['progress_lines']}",
            flush=True,
        )
    report = {
        "command": f"adaptrack run {args.scenario}",
        "mode": "venv" if args.venv else "copy of src/, empty caches",
        "machine": {
            "cores": os.cpu_count(),
            "python": platform.python_version(),
            "load_average_start": [round(x, 2) for x in load],
            "load_average_end": [round(x, 2) for x in os.getloadavg()],
        },
        "ratio_wall_median": statistics.median(r["ratio_wall"] for r in rows),
        "ratio_cpu_median": statistics.median(r["ratio_cpu"] for r in rows),
        "first_wall_median_s": statistics.median(r["first"]["wall_s"] for r in rows),
        "later_wall_median_s": statistics.median(r["later_median_wall_s"] for r in rows),
        "rows": rows,
    }
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"median: first {report['first_wall_median_s']:.2f} s, later {report['later_wall_median_s']:.2f} s, "
        f"{report['ratio_wall_median']:.2f}x wall ({report['ratio_cpu_median']:.2f}x CPU); load average "
        f"{report['machine']['load_average_start']} -> {report['machine']['load_average_end']}; wrote {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
