"""Numbers that survive a second look (issue 23, items 1-5), each through the command line as a user runs it.

* every bundled scenario, the bundled sweep (shrunk), each docs example and README command runs
  to a complete output folder with every default output on (report.html included), and the
  report's tables take every shape a summary.json field can have;
* the step check follows the run: a step that will diverge is refused before the run with the
  step that works, and a fine step gets no warning;
* metrics a reader can rank by: no RMSE of a diverged run, a status that says when the numbers
  are mostly numerical, the final window shortened and labelled on a short run, the truth per
  payload phase;
* fair baselines: a start on the desired trajectory (no start-up transient), the accuracy
  estimate where the headline metric is read;
* honest plant records: the MuJoCo plant's clipping off unless asked for, counted when on, and a
  missing mujoco package a one-line exit 2 with the install command.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from adaptrack.outputs.report_tables import metrics_tables

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((REPO / "scenarios").glob("*.yaml"))
ENV = {**os.environ, "PYTHONPATH": str(REPO / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _cli(*args, cwd: Path | None = None, timeout: float = 1800, prelude: str = "") -> subprocess.CompletedProcess:
    """``python3 -m adaptrack ARGS`` as a user types it (``prelude``: Python run first, e.g. to hide a module)."""
    command = [sys.executable, "-m", "adaptrack", *map(str, args)]
    if prelude:
        command = [
            sys.executable,
            "-c",
            f"{prelude}\nimport sys\nfrom adaptrack.cli.main import main\n"
            f"sys.argv[0] = 'adaptrack'\nsys.exit(main({[str(a) for a in args]!r}))",
        ]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, cwd=cwd, env=ENV)


def _table(path: Path) -> tuple[list[str], np.ndarray]:
    header = path.read_text().splitlines()[0].split(",")
    data = np.genfromtxt(path, delimiter=",", skip_header=1)
    return header, np.atleast_2d(data)


def assert_complete(proc: subprocess.CompletedProcess, out: Path) -> dict:
    """A run that ended normally with every default output: the folder holds its manifest, report.html included."""
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    files = {p.name for p in out.iterdir()}
    assert files == {*summary["manifest"], "summary.json"}, (files, sorted(summary["manifest"]))
    for name, entry in summary["manifest"].items():
        assert (out / name).stat().st_size == entry["bytes"] > 0, name
    assert "report.html" in files and (out / "report.html").read_text().rstrip().endswith("</html>")
    for name, entry in summary["controllers"].items():
        assert entry["file"] in files and entry["status"] in ("ok", "inaccurate"), (name, entry["status"])
    wanted = summary.get("outputs", {}).get("plots") or []
    assert all(f"{stem}.png" in files for stem in wanted), (wanted, files)  # PNG figures only on request
    return summary


# ----------------------------------------------------------------------------------------------
# 1. every bundled scenario, docs example and README command: a complete folder
# ----------------------------------------------------------------------------------------------


def test_report_tables_take_every_shape_a_field_can_have():
    # One controller's field a string, another's a mapping (the slotine_li_two_link crash: `model:
    # nominal` against `model: {scaled: 0.5}`), a list of rows against an empty list or None, a
    # mapping with matrices and number lists, a mapping holding rows (not flat), a bare number.
    matrix = [[1.0, 2.0], [3.0, 4.0]]
    summary = {
        "controllers": {
            "a": {
                "rmse": 0.1,
                "model": "nominal",
                "phases": [{"t_start": 0.0, "rmse": 0.1}],
                "gains": {"K_p": matrix},
                "recovery": [],
                "odd": {"rows": [{"x": 1}]},
                "vector": [1.0, 2.0],
                "note": None,
                "flag": True,
            },
            "b": {
                "rmse": None,
                "model": {"scaled": 0.5},
                "phases": None,
                "gains": {"K_p": [[2.0, 0.0], [0.0, 2.0]]},
                "recovery": [{"t_event": 1.0, "recovered": False}],
                "odd": 3.0,
                "vector": "n/a",
                "diverged": {"message": "boom"},
            },
            "c": {"model": {"perturbed": {"relative": 0.1, "seed": 2}}, "extra": {"nested": {"deep": 1.5}}},
        }
    }
    page = metrics_tables(summary)
    for text in (
        "nominal",
        "scaled",
        "0.5",
        "perturbed",
        "relative",
        "deep",
        "boom",
        "diag(2, 2)",
        "2&times;2 matrix",
        "Per payload phase",
        "Recovery after payload events",
        "n/a",
    ):
        assert text in page, text
    # Every controller is a row of the model table, whatever shape its model has.
    model_table = page.split("<h3>Model of each controller")[1].split("</table>")[0]
    assert all(f"<td>{name}</td>" in model_table for name in ("a", "b", "c"))


def _sweep_copy(tmp_path: Path) -> Path:
    """The bundled sweep, shrunk (2 masses, 2 s): copied by `adaptrack init` as a user would, then edited."""
    proc = _cli("init", "panda_payload_mass", tmp_path / "sweep")
    assert proc.returncode == 0, proc.stderr
    path = tmp_path / "sweep" / "my_panda_payload_mass.yaml"  # init names its copy my_<name>
    text = path.read_text().replace("simulation.duration: 10.0", "simulation.duration: 2.0")
    text = text.replace("{linspace: [0.5, 4.0, 16]}", "{linspace: [0.5, 4.0, 2]}")
    assert "linspace: [0.5, 4.0, 2]" in text and "duration: 2.0" in text
    path.write_text(text)
    return path


@pytest.mark.slow
def test_every_bundled_scenario_runs_to_a_complete_folder_with_every_output(tmp_path):
    """Each bundled scenario in full, as `adaptrack run NAME` (two at a time, longest first)."""

    def run(path: Path):
        return path.stem, _cli("run", path.stem, "--out", tmp_path / path.stem, "--quiet")

    with ThreadPoolExecutor(max_workers=2) as pool:
        results = dict(pool.map(run, SCENARIOS))
    failures = {}
    for name, proc in results.items():
        try:
            assert_complete(proc, tmp_path / name)
        except AssertionError as exc:
            failures[name] = str(exc)[:2000]
    assert not failures, failures


@pytest.mark.slow
def test_the_bundled_sweep_runs_to_a_complete_folder(tmp_path):
    path = _sweep_copy(tmp_path)
    out = tmp_path / "sweep_out"
    proc = _cli("sweep", path, "--workers", "1", "--out", out, "--quiet", timeout=1800)
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    assert proc.returncode == 0, proc.stdout + proc.stderr
    record = json.loads((out / "sweep.json").read_text())
    assert record["complete"] is True
    lines = (out / "results.csv").read_text().splitlines()
    assert len(lines) == 3 and "slotine_li.rmse_last5" in lines[0], lines[:1]
    assert (out / "report.html").stat().st_size > 0
    assert {"rmse_last5_vs_payloads_0_mass.png", "max_abs_error_vs_payloads_0_mass.png"} <= {
        p.name for p in out.iterdir()
    }


#: The commands of README.md and docs/*.md that write a run folder (the scenario path relative to the repository).
DOC_COMMANDS = {
    "readme-quick-start": ["run", "scenarios/panda_payload.yaml"],
    "readme-bundled-name": ["run", "lesson"],
    "readme-set-mass": ["run", "scenarios/panda_payload.yaml", "--set", "payloads.0.mass=3.5"],
    "readme-html": ["run", "lesson", "--html", "{out}/lesson.html"],
    "scenarios-md-kd": ["run", "scenarios/lesson.yaml", "--set", "controller.gains.K_D=10"],
    "mujoco-md": ["run", "scenarios/panda_payload.yaml", "--set", "plant.engine=mujoco"],
    "mujoco-md-timestep": [
        "run",
        "scenarios/panda_payload.yaml",
        "--set",
        "plant.engine=mujoco",
        "--set",
        "plant.timestep=0.0005",
    ],
    "mujoco-md-swap": ["run", "scenarios/panda_payload_swap.yaml", "--set", "plant.engine=mujoco"],
    # docs/baselines.md's compare: example on the two-link arm
    "baselines-md-compare": [
        "run",
        "scenarios/two_link.yaml",
        "--set",
        "compare=[fixed_model, {type: computed_torque, name: ct_oracle, model: true}, "
        "{type: computed_torque, name: ct_half, model: {scaled: 0.5}}, "
        "{type: pd_gravity, gains: {K_p: [400, 200], K_v: [40, 20]}}]",
    ],
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DOC_COMMANDS))
def test_each_docs_and_readme_command_runs_to_a_complete_folder(name, tmp_path):
    out = tmp_path / "out"
    args = [a.replace("{out}", str(tmp_path)) for a in DOC_COMMANDS[name]]
    proc = _cli(*args, "--out", out, "--quiet", cwd=REPO)
    assert_complete(proc, out)
    if name == "readme-html":
        assert (tmp_path / "lesson.html").read_text().rstrip().endswith("</html>")


@pytest.mark.slow
def test_readme_init_then_run_the_copy(tmp_path):
    proc = _cli("init", "lesson", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    proc = _cli("run", "my_lesson.yaml", "--quiet", cwd=tmp_path)
    assert_complete(proc, tmp_path / "out" / "my_lesson")


@pytest.mark.slow
def test_the_docs_realtime_example_runs():
    proc = subprocess.run(
        [sys.executable, str(REPO / "docs" / "examples" / "realtime_mujoco.py"), "--seconds", "0.5"],
        capture_output=True,
        text=True,
        timeout=600,
        env=ENV,
        cwd=REPO,
    )
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr


# ----------------------------------------------------------------------------------------------
# 2. the step check along the run
# ----------------------------------------------------------------------------------------------


def test_5_ms_on_the_books_two_link_is_refused_with_the_step_that_works(tmp_path):
    # Along the book's trajectory the fastest mode is ~1.5x the initial one: 5 ms was accepted with a
    # warning and diverged at 0.23 s (exit 3). Refused before the run, one line, with the step that works.
    proc = _cli("run", "slotine_li_two_link", "--set", "simulation.dt=0.005", "--out", tmp_path / "bad", "--quiet")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "RK4 is unstable at dt = 0.005 s" in lines[0] and "along the run" in lines[0], lines[0]
    assert not (tmp_path / "bad").exists()
    suggested = float(re.search(r"use dt <= ([0-9.e-]+) s", lines[0]).group(1))
    assert suggested == 0.002
    # The step it names works: the run completes, every controller ok, no warning.
    ok = _cli("run", "slotine_li_two_link", "--set", f"simulation.dt={suggested}", "--out", tmp_path / "ok", "--quiet")
    summary = assert_complete(ok, tmp_path / "ok")
    assert "warning" not in ok.stderr, ok.stderr
    assert {entry["status"] for entry in summary["controllers"].values()} == {"ok"}


def test_2_ms_gets_no_warning_because_its_integration_error_is_negligible(tmp_path):
    # 2 ms warned (dt |lambda| > 0.5) although its integration error is ~1e-4 of the RMSE; the warning is
    # now the accuracy estimate's, tied to the tracking error.
    proc = _cli(
        "run",
        "slotine_li_two_link",
        "--set",
        "simulation.dt=0.002",
        "--out",
        tmp_path,
        "--quiet",
        "--no-plots",
        "--no-report",
    )
    assert proc.returncode == 0, proc.stderr
    assert "warning" not in proc.stderr, proc.stderr
    entry = json.loads((tmp_path / "summary.json").read_text())["controllers"]["slotine_li"]
    assert entry["integration"]["q_ratio"] < 1e-3 and entry["integration"]["warning"] is None


def test_lambda_5000_at_1_ms_is_refused_again():
    # With the estimates at zero the mode -Lambda is hidden; it appears as adaptation approaches the
    # truth, and the run diverged. The check linearizes with the estimates at the truth too.
    proc = _cli("check", "slotine_li_two_link", "--set", "controller.gains.Lambda=5000")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    line = proc.stderr.strip()
    assert "\n" not in line and "lambda = -5000 1/s along the run" in line and "estimates at the truth" in line, line
    assert "use dt <= 0.0002 s" in line, line


# ----------------------------------------------------------------------------------------------
# 3. metrics a reader can rank by
# ----------------------------------------------------------------------------------------------


def test_a_diverged_run_prints_no_rmse_and_says_diverged(tmp_path):
    proc = _cli(
        "run",
        REPO / "scenarios" / "lesson.yaml",
        "--out",
        tmp_path,
        "--no-plots",
        "--no-report",
        "--set",
        "controller.adaptation.gamma=1e9",
        "--set",
        "payloads=[{frame: link, mass: 1.0, inertia: [0.01, 0.01, 0.01], attach: 1.0}]",
    )
    assert proc.returncode == 3, proc.stderr
    assert "Tracking RMSE: none (the run diverged)" in proc.stdout, proc.stdout
    row = next(line for line in proc.stdout.splitlines() if line.startswith("slotine_li "))
    assert row.split()[1:] == ["-", "-", "-", "-", "DIVERGED"], row
    assert not re.search(r"e\+\d\d", proc.stdout.split("parameter")[0]), proc.stdout  # no 1e26 anywhere above
    entry = json.loads((tmp_path / "summary.json").read_text())["controllers"]["slotine_li"]
    assert entry["status"] == "diverged" and "rmse" not in entry and "rmse" in entry["partial_until_divergence"]


def test_a_run_whose_error_is_integration_error_is_not_ok(tmp_path):
    # Computed torque on the exact model at 8 ms: its tracking error is all integration error (the
    # estimate is ~100 % of it). It said "ok"; it says "inaccurate", in summary.json and the terminal.
    proc = _cli(
        "run",
        REPO / "scenarios" / "two_link.yaml",
        "--out",
        tmp_path,
        "--no-plots",
        "--no-report",
        "--set",
        "simulation.dt=0.008",
        "--set",
        "simulation.duration=8",
        "--set",
        "controller.type=computed_torque",
        "--set",
        "compare=[]",
    )
    assert proc.returncode == 0, proc.stderr
    entry = json.loads((tmp_path / "summary.json").read_text())["controllers"]["computed_torque"]
    ratio = max(entry["integration"]["q_ratio"], entry["integration"]["dq_ratio"])
    assert 0.5 <= ratio < 2.0
    assert entry["status"] == "inaccurate" and "of the" in entry["status_reason"], entry
    row = next(line for line in proc.stdout.splitlines() if line.startswith("computed_torque "))
    assert row.endswith("INACCURATE"), row


def test_the_final_window_of_a_short_run_is_shortened_and_labelled(tmp_path):
    # "last 5 s" of a 3 s run was silently the whole run: it is the last 1.5 s, labelled so, and the RMSE
    # definition (over samples and joints) is printed and recorded.
    proc = _cli("run", "slotine_li_two_link", "--out", tmp_path, "--quiet", "--no-plots", "--no-report")
    assert proc.returncode == 0, proc.stderr
    assert "last 1.5 s [rad]" in proc.stdout and "last 5 s" not in proc.stdout, proc.stdout
    assert "mean over the samples k and the joints j" in proc.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "joints j of e_j(t_k)^2" in summary["metrics"]["rmse"] and summary["metrics"]["last_window"] == 1.5
    for name, entry in summary["controllers"].items():
        assert "rmse_last5" not in entry and entry["last_window"] == 1.5
        header, data = _table(tmp_path / entry["file"])
        t = data[:, 0]
        e = data[:, [i for i, h in enumerate(header) if h.startswith("e_")]]
        assert entry["rmse_last1.5"] == pytest.approx(math.sqrt(np.mean(e[t >= 1.5 - 1e-9] ** 2)), rel=1e-9), name
        assert entry["rmse"] == pytest.approx(math.sqrt(np.mean(e**2)), rel=1e-9), name  # over samples and joints alike
        # the accuracy estimate is compared where that metric is read
        assert entry["integration"]["compared_over"] == [1.5, 3.0], name


def test_the_truth_of_every_payload_phase_is_in_the_summary(tmp_path):
    proc = _cli(
        "run",
        REPO / "scenarios" / "two_link.yaml",
        "--out",
        tmp_path,
        "--no-plots",
        "--no-report",
        "--quiet",
        "--set",
        "simulation.duration=4.0",
        "--set",
        "compare=[]",
        "--set",
        "payloads=[{frame: tool, mass: 1.5, inertia: [0.002, 0.002, 0.002], attach: 1.5, detach: 3.0}]",
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["parameter_phase_starts"] == [0.0, 1.5, 3.0]
    mass = summary["parameters"]["forearm.m"]
    nominal = mass["true_by_phase"][0]
    assert mass["true_by_phase"] == pytest.approx([nominal, nominal + 1.5, nominal], rel=1e-12)
    assert mass["true"] == mass["true_by_phase"][-1]


# ----------------------------------------------------------------------------------------------
# 4. fair baselines
# ----------------------------------------------------------------------------------------------


def test_the_start_is_on_the_desired_trajectory_no_start_up_transient(tmp_path):
    # q0 = q_d(0) and dq0 = dq_d(0) unless the scenario sets them: computed torque on the exact model then
    # tracks to integration error from t = 0 (0.83 mrad RMSE of pure start-up transient with dq0 = 0).
    proc = _cli(
        "run",
        REPO / "scenarios" / "two_link.yaml",
        "--out",
        tmp_path,
        "--no-plots",
        "--no-report",
        "--quiet",
        "--set",
        "simulation.duration=2.0",
        "--set",
        "controller.type=computed_torque",
        "--set",
        "compare=[]",
    )
    assert proc.returncode == 0, proc.stderr
    entry = json.loads((tmp_path / "summary.json").read_text())["controllers"]["computed_torque"]
    assert entry["rmse"] < 1e-8, entry["rmse"]
    header, data = _table(tmp_path / entry["file"])
    col = {h: i for i, h in enumerate(header)}
    for joint in ("shoulder", "elbow"):
        assert data[0, col[f"q_{joint}"]] == data[0, col[f"q_d_{joint}"]]
    # dq_d(0) of the sines: sum of amplitude * omega * cos(phase)
    assert abs(data[0, col["dq_shoulder"]]) > 0.1


def test_the_accuracy_estimate_covers_the_window_of_the_headline_metric(tmp_path):
    # A 24 s run: the estimate was compared on [15, 20] s while rmse_last5 is read on [19, 24] s.
    proc = _cli(
        "run",
        REPO / "scenarios" / "two_link.yaml",
        "--out",
        tmp_path,
        "--no-plots",
        "--no-report",
        "--quiet",
        "--set",
        "simulation.duration=24",
        "--set",
        "compare=[]",
    )
    assert proc.returncode == 0, proc.stderr
    entry = json.loads((tmp_path / "summary.json").read_text())["controllers"]["slotine_li"]
    assert entry["integration"]["window"] == [0.0, 24.0] and entry["integration"]["compared_over"] == [19.0, 24.0]
    assert entry["integration"]["tracking_error"] == pytest.approx(entry["rmse_last5"], rel=1e-9)


# ----------------------------------------------------------------------------------------------
# 5. honest plant records
# ----------------------------------------------------------------------------------------------


def test_mujoco_clipping_is_off_unless_asked_and_counted_when_on(tmp_path):
    base = ["--set", "plant.engine=mujoco", "--set", "compare=[]", "--no-plots", "--no-report"]
    off = _cli("run", "panda_payload", "--out", tmp_path / "off", *base, "--set", "simulation.duration=2")
    assert off.returncode == 0, off.stderr
    summary = json.loads((tmp_path / "off" / "summary.json").read_text())
    assert summary["engine"]["ctrlrange"] is False and summary["plant"]["saturation"] is False
    assert summary["controllers"]["slotine_li"]["clipping"] == {"clips": False}
    # Asked for: the motors clip at the effort limits, and the record says how often, per joint.
    on = _cli("run", "panda_payload_swap", "--out", tmp_path / "on", *base, "--set", "plant.saturation=true")
    assert on.returncode == 0, on.stderr
    summary = json.loads((tmp_path / "on" / "summary.json").read_text())
    assert summary["engine"]["ctrlrange"] is True
    clipping = summary["controllers"]["slotine_li"]["clipping"]
    header, data = _table(tmp_path / "on" / "trajectory.csv")
    col = {h: i for i, h in enumerate(header)}
    for joint, limit in clipping["limits"].items():
        tau, command = data[:, col[f"tau_{joint}"]], data[:, col[f"tau_cmd_{joint}"]]
        expected = int(np.count_nonzero((np.abs(tau) >= limit * (1 - 1e-12)) & (tau != command)))
        assert clipping["samples_clipped"][joint] == expected, joint
    clipped = {j: c for j, c in clipping["samples_clipped"].items() if c}
    assert clipped, clipping  # the swap's heavy payload drives a wrist joint into its limit
    for joint, count in clipped.items():
        assert f"{joint} {count}" in on.stdout, on.stdout


def test_mujoco_engine_without_the_package_is_one_line_with_the_install_command(tmp_path):
    proc = _cli(
        "run",
        "panda_payload",
        "--set",
        "plant.engine=mujoco",
        "--out",
        tmp_path / "out",
        prelude="import sys; sys.modules['mujoco'] = None",
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "plant.engine" in lines[0] and "pip install 'adaptrack[mujoco]'" in lines[0], lines[0]
    assert not (tmp_path / "out").exists()
