r"""The ``adaptrack`` command line end to end: what it prints, what it writes, and exit codes.

* ``run scenarios/lesson.yaml`` reproduces the lesson's figures and its ``lesson_results.csv``
  matches a direct NumPy implementation of the lesson's equations (sections 8-9:
  :math:`2.5\ddot q + 0.8\dot q + 5\sin q = \tau`, :math:`\hat\theta(0) = [1.2, 0.2, 2.0]`,
  :math:`q_d = 0.6\sin 0.5t + 0.2\sin 1.2t`, :math:`\lambda = 3`, :math:`k_s = 8`,
  :math:`\Gamma = \mathrm{diag}(2, 1, 1.5)`, RK4 with 1 ms for 20 s) written here;
* a diverging run exits 3, names time, quantity and joint, and keeps its partial results;
* the same scenario gives byte-identical CSVs;
* a scenario copied elsewhere (relative URDF path, edited payload mass) runs from another
  working directory with paths resolved against the scenario file;
* ``summary.json`` and the CSV layout; ``show``, ``robots`` and ``--set``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML

from adaptrack.cli.main import main

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"


def cli(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m adaptrack.cli.main ARGS`` as a real process."""
    return subprocess.run(
        [sys.executable, "-m", "adaptrack.cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
    )


def run_in_process(argv: list[str], capsys) -> tuple[int, str, str]:
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """Header and data (empty cells as NaN) of a CSV written by adaptrack."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    header = rows[0]
    data = np.array([[float(v) if v != "" else math.nan for v in row] for row in rows[1:]], dtype=float)
    return header, data.reshape(len(rows) - 1, len(header))


def rt_yaml() -> YAML:
    yaml = YAML()  # round trip: keeps the comments of a copied scenario
    yaml.preserve_quotes = True
    return yaml


# ----------------------------------------------------------------------------------------------
# the lesson
# ----------------------------------------------------------------------------------------------


def lesson_reference() -> dict[str, np.ndarray]:
    """Sections 8-9 of the lesson, integrated by hand with plain floats (x = [q, q', J, b, h])."""
    J, B, H = 2.5, 0.8, 5.0
    lam, k_s = 3.0, 8.0
    gamma = (2.0, 1.0, 1.5)
    dt, t_final = 0.001, 20.0

    def desired(t):
        return (
            0.6 * math.sin(0.5 * t) + 0.2 * math.sin(1.2 * t),
            0.3 * math.cos(0.5 * t) + 0.24 * math.cos(1.2 * t),
            -0.15 * math.sin(0.5 * t) - 0.288 * math.sin(1.2 * t),
        )

    def control(t, x):
        q, dq = x[0], x[1]
        qd, dqd, ddqd = desired(t)
        e, de = q - qd, dq - dqd
        s = de + lam * e
        y = (ddqd - lam * de, dq, math.sin(q))
        tau = y[0] * x[2] + y[1] * x[3] + y[2] * x[4] - k_s * s
        return tau, y, s, qd

    def rhs(t, x):
        tau, y, s, _ = control(t, x)
        ddq = (tau - B * x[1] - H * math.sin(x[0])) / J
        return (x[1], ddq, -gamma[0] * y[0] * s, -gamma[1] * y[1] * s, -gamma[2] * y[2] * s)

    def add(x, k, h):
        return tuple(a + h * b for a, b in zip(x, k))

    steps = int(round(t_final / dt)) + 1
    x = (0.0, 0.0, 1.2, 0.2, 2.0)
    out = np.empty((steps, 9))
    for i in range(steps):
        t = i * dt
        tau, _, s, qd = control(t, x)
        out[i] = (t, x[0], qd, x[0] - qd, s, tau, x[2], x[3], x[4])
        if i + 1 < steps:
            k1 = rhs(t, x)
            k2 = rhs(t + dt / 2, add(x, k1, dt / 2))
            k3 = rhs(t + dt / 2, add(x, k2, dt / 2))
            k4 = rhs(t + dt, add(x, k3, dt))
            x = tuple(xi + dt / 6 * (a + 2 * b + 2 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4))
    return {"columns": out}


@pytest.fixture(scope="module")
def lesson_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("lesson") / "out"
    proc = cli("run", SCENARIOS / "lesson.yaml", "--out", out)
    return proc, out


def test_lesson_prints_the_published_figures(lesson_run):
    proc, out = lesson_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert "Tracking RMSE: 0.034508" in proc.stdout
    assert "[0.901339, 0.344138, 3.065208]" in proc.stdout
    assert {"trajectory.csv", "lesson_results.csv", "summary.json"} <= {p.name for p in out.iterdir()}


def test_lesson_csv_matches_the_lesson_equations(lesson_run):
    proc, out = lesson_run
    assert proc.returncode == 0, proc.stderr
    header, data = read_csv(out / "lesson_results.csv")
    assert header == "time,q,q_d,error,s,torque,J_hat,b_hat,h_hat".split(",")
    ref = lesson_reference()["columns"]
    assert data.shape == ref.shape == (20001, 9)
    assert np.isfinite(data).all()
    worst = np.max(np.abs(data - ref), axis=0)
    assert np.all(worst < 1e-6), dict(zip(header, worst))
    rmse = math.sqrt(np.mean(ref[:, 3] ** 2))
    assert f"{rmse:.6f}" == "0.034508"
    assert [f"{v:.6f}" for v in ref[-1, 6:]] == ["0.901339", "0.344138", "3.065208"]


def test_lesson_trajectory_csv_agrees_with_lesson_csv(lesson_run):
    _, out = lesson_run
    header, data = read_csv(out / "trajectory.csv")
    assert header == [
        "time",
        "q_joint",
        "dq_joint",
        "q_d_joint",
        "e_joint",
        "s_joint",
        "tau_joint",
        "J_hat",
        "b_hat",
        "h_hat",
        "V",
    ]
    _, lesson = read_csv(out / "lesson_results.csv")
    col = {name: i for i, name in enumerate(header)}
    for mine, theirs in (
        ("time", 0),
        ("q_joint", 1),
        ("q_d_joint", 2),
        ("e_joint", 3),
        ("s_joint", 4),
        ("tau_joint", 5),
        ("J_hat", 6),
        ("b_hat", 7),
        ("h_hat", 8),
    ):
        assert np.allclose(data[:, col[mine]], lesson[:, theirs], rtol=0, atol=1e-12), mine


# ----------------------------------------------------------------------------------------------
# divergence
# ----------------------------------------------------------------------------------------------


def test_divergence_exits_3_and_keeps_partial_results(tmp_path: Path):
    """Γ = 10⁹ I on the lesson blows up within a few steps: θ̂ and then τ overflow to inf/NaN."""
    out = tmp_path / "out"
    proc = cli("run", SCENARIOS / "lesson.yaml", "--out", out, "--no-plots", "--set", "controller.adaptation.gamma=1e9")
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False
    entry = summary["controllers"]["slotine_li"]
    assert entry["completed"] is False
    diverged = entry["diverged"]
    assert diverged["quantity"] in ("q", "dq", "tau", "theta_hat")
    assert diverged["name"] == "joint"
    t_div = diverged["time"]
    assert 0 < t_div < 20.0
    errors = [line for line in proc.stderr.splitlines() if line.startswith("adaptrack: error:")]
    assert len(errors) == 1, proc.stderr
    line = errors[0]
    assert f"t = {t_div:.6g} s" in line and f"{diverged['quantity']} of 'joint'" in line, line
    assert "partial results kept" in line
    header, data = read_csv(out / "trajectory.csv")
    assert header[0] == "time" and header[-1] == "V"
    time = data[:, 0]
    assert time.size >= 1
    assert np.allclose(time, np.arange(time.size) * 1e-3, rtol=0, atol=1e-12), "rows are the first steps"
    assert time[-1] <= t_div + 1e-12 and time[-1] >= t_div - 1e-3 - 1e-12, (time[-1], t_div)
    before = time < t_div - 1e-12
    assert before.any()
    assert np.isfinite(data[before][:, :-1]).all(), "every row before the divergence is finite"
    assert (out / "lesson_results.csv").exists()


# ----------------------------------------------------------------------------------------------
# reproducibility
# ----------------------------------------------------------------------------------------------


def test_same_scenario_and_seed_give_byte_identical_csv(tmp_path: Path, capsys):
    files = ("trajectory.csv", "trajectory_computed_torque.csv", "trajectory_pd_gravity.csv")
    outputs = []
    for i in range(2):
        out = tmp_path / f"run{i}"
        code, _, err = run_in_process(
            [
                "run",
                SCENARIOS / "two_link.yaml",
                "--out",
                out,
                "--no-plots",
                "--quiet",
                "--set",
                "simulation.duration=1.5",
            ],
            capsys,
        )
        assert code == 0, err
        outputs.append({name: (out / name).read_bytes() for name in files})
    for name in files:
        assert len(outputs[0][name]) > 1000
        assert outputs[0][name] == outputs[1][name], f"{name} differs between two identical runs"


# ----------------------------------------------------------------------------------------------
# a scenario copied elsewhere, run from another working directory
# ----------------------------------------------------------------------------------------------


def test_copied_scenario_with_relative_urdf_runs_from_another_cwd(tmp_path: Path):
    project = tmp_path / "project"
    (project / "robots").mkdir(parents=True)
    (project / "scenarios").mkdir()
    shutil.copy(REPO / "robots" / "two_link_planar.urdf", project / "robots" / "two_link_planar.urdf")
    yaml = rt_yaml()
    data = yaml.load((SCENARIOS / "two_link.yaml").read_text())
    del data["robot"]["name"]
    data["robot"]["urdf"] = "../robots/two_link_planar.urdf"
    data["payloads"] = [
        {"name": "can", "frame": "tool", "mass": 0.4, "com": [0.0, 0.0, 0.01], "shape": {"cylinder": [0.03, 0.1]}}
    ]
    data["simulation"]["duration"] = 0.5
    data["compare"] = ["computed_torque"]
    data["outputs"] = {"folder": "results/arm", "plots": []}
    scenario = project / "scenarios" / "arm.yaml"
    with open(scenario, "w") as handle:
        yaml.dump(data, handle)
    # edit the payload mass in place, as a user would
    data = yaml.load(scenario.read_text())
    data["payloads"][0]["mass"] = 1.25
    with open(scenario, "w") as handle:
        yaml.dump(data, handle)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    proc = cli("run", Path("..") / "project" / "scenarios" / "arm.yaml", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert list(elsewhere.iterdir()) == [], "nothing is written into the working directory"
    results = project / "scenarios" / "results" / "arm"
    summary = json.loads((results / "summary.json").read_text())
    assert summary["scenario"] == str(scenario.resolve())
    assert summary["robot"]["source"] == "urdf"
    assert summary["robot"]["urdf"] == str((project / "robots" / "two_link_planar.urdf").resolve())
    assert Path(summary["robot"]["urdf"]).is_absolute()
    assert summary["payloads"][0]["mass"] == 1.25
    assert summary["payloads"][0]["frame"] == "tool"
    assert summary["simulation"]["duration"] == 0.5
    assert (results / "trajectory.csv").exists() and (results / "trajectory_computed_torque.csv").exists()

    # `check` from there too
    proc = cli("check", "../project/scenarios/arm.yaml", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert (
        proc.stdout.strip()
        == f"{scenario.resolve()}: ok (two_link_planar, 2 DOF; controllers: slotine_li, computed_torque)"
    )


def test_copied_bundled_scenario_with_new_mass(tmp_path: Path):
    copies = tmp_path / "copies"
    copies.mkdir()
    yaml = rt_yaml()
    text = (SCENARIOS / "panda_payload.yaml").read_text()
    data = yaml.load(text)
    assert data["payloads"][0]["mass"] == 2.0
    data["payloads"][0]["mass"] = 2.75
    scenario = copies / "my_panda.yaml"
    with open(scenario, "w") as handle:
        yaml.dump(data, handle)
    assert "# Panda picks up" in scenario.read_text(), "comments survive the edit"
    cwd = tmp_path / "somewhere"
    cwd.mkdir()
    proc = cli(
        "run",
        scenario,
        "--out",
        "res",
        "--no-plots",
        "--quiet",
        "--set",
        "simulation.duration=0.2",
        "--set",
        "compare=[]",
        cwd=cwd,
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((cwd / "res" / "summary.json").read_text())
    assert summary["name"] == "panda_payload"
    assert summary["scenario"] == str(scenario)
    assert summary["payloads"][0]["mass"] == 2.75
    assert summary["robot"]["locked_joints"] == ["panda_finger_joint1", "panda_finger_joint2"]


# ----------------------------------------------------------------------------------------------
# summary.json and the CSV layout
# ----------------------------------------------------------------------------------------------

TWO_LINK_OVERRIDES = ["simulation.duration=1.0"]


@pytest.fixture(scope="module")
def two_link_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("two_link") / "out"
    args = ["run", SCENARIOS / "two_link.yaml", "--out", out, "--no-plots", "--quiet"]
    for item in TWO_LINK_OVERRIDES:
        args += ["--set", item]
    code = main([str(a) for a in args])
    assert code == 0
    return out, json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def panda_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("panda") / "out"
    code = main(
        [
            "run",
            str(SCENARIOS / "panda_payload.yaml"),
            "--out",
            str(out),
            "--quiet",
            "--plots",
            "--set",
            "simulation.duration=0.3",
        ]
    )
    assert code == 0
    return out, json.loads((out / "summary.json").read_text())


def test_summary_identifies_the_run(two_link_run):
    _, summary = two_link_run
    path = SCENARIOS / "two_link.yaml"
    assert summary["scenario"] == str(path.resolve())
    assert summary["name"] == "two_link"
    expected = hashlib.sha256(path.read_bytes() + "\n".join(TWO_LINK_OVERRIDES).encode()).hexdigest()
    assert summary["scenario_sha256"] == expected
    assert summary["seed"] == 0
    assert summary["complete"] is True
    versions = summary["versions"]
    for dist in ("python", "adaptrack", "pin", "numpy", "pydantic", "ruamel.yaml"):
        assert versions.get(dist) and versions[dist] != "not installed", dist
    assert summary["volatile"]["wall_time"] > 0
    assert summary["simulation"] == {"dt": 0.001, "duration": 1.0, "integrator": "rk4", "gravity": [0.0, 0.0, -9.81]}
    assert summary["controller_under_test"] == "slotine_li"


def test_summary_hash_changes_with_the_overrides(tmp_path: Path, capsys):
    out = tmp_path / "out"
    code, _, err = run_in_process(
        ["run", SCENARIOS / "two_link.yaml", "--out", out, "--no-plots", "--quiet", "--set", "simulation.duration=0.2"],
        capsys,
    )
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    other = hashlib.sha256((SCENARIOS / "two_link.yaml").read_bytes() + b"simulation.duration=1.0").hexdigest()
    assert summary["scenario_sha256"] != other
    assert len(summary["scenario_sha256"]) == 64


def test_summary_robot_and_metrics(two_link_run):
    _, summary = two_link_run
    robot = summary["robot"]
    assert robot["name"] == "two_link_planar"
    assert robot["source"] == "bundled"
    assert Path(robot["urdf"]).is_absolute() and Path(robot["urdf"]).is_file()
    assert robot["urdf"] == str((REPO / "robots" / "two_link_planar.urdf").resolve())
    assert robot["locked_joints"] == []
    assert robot["dof"] == 2 and robot["joints"] == ["shoulder", "elbow"]
    assert summary["payloads"] == []
    assert set(summary["controllers"]) == {"slotine_li", "computed_torque", "pd_gravity"}
    for name, entry in summary["controllers"].items():
        assert entry["last_window"] == 0.5  # a 1 s run: its last half, labelled so
        for key in ("rmse", "rmse_last0.5", "max_abs_error"):
            assert isinstance(entry[key], float) and math.isfinite(entry[key]) and entry[key] >= 0, (name, key)
        assert entry["rmse"] <= entry["max_abs_error"]
        assert entry["completed"] is True
        assert entry["csv"] == ("trajectory.csv" if name == "slotine_li" else f"trajectory_{name}.csv")
        assert set(entry["rmse_per_joint"]) == {"shoulder", "elbow"}
    parameters = summary["parameters"]
    assert len(parameters) == 22  # 2 links x 10 inertial + 2 viscous
    for name, p in parameters.items():
        assert set(p) >= {"true", "initial", "final"}, name
        assert p["initial"] == pytest.approx(0.5 * p["true"], rel=1e-12, abs=1e-15), name  # scale: 0.5
    assert "upper_arm.m" in parameters and "elbow.viscous" in parameters


def test_summary_of_a_payload_run(panda_run):
    out, summary = panda_run
    robot = summary["robot"]
    assert robot["name"] == "panda" and robot["dof"] == 7
    assert robot["locked_joints"] == ["panda_finger_joint1", "panda_finger_joint2"]
    assert Path(robot["urdf"]).is_absolute() and Path(robot["urdf"]).is_file()
    (payload,) = summary["payloads"]
    assert payload["name"] == "box_2kg" and payload["frame"] == "panda_hand_tcp"
    assert payload["mass"] == 2.0
    assert payload["com"] == [0.0, 0.0, 0.04]
    box = 2.0 * (0.08**2 + 0.08**2) / 12  # solid box about its centre
    assert np.allclose(payload["inertia"], np.diag([box, box, box]), rtol=1e-12, atol=1e-15)
    assert payload["t_on"] == 0.0 and payload["t_off"] is None
    assert payload["shape"] == {"box": [0.08, 0.08, 0.08]}
    assert set(summary["controllers"]) == {"slotine_li", "fixed_model"}
    names = list(summary["parameters"])
    assert len(names) == 10 and all(n.startswith("panda_link7.") for n in names)
    # the plant carries the payload: true mass of the link = nominal + 2 kg
    m = summary["parameters"]["panda_link7.m"]
    assert m["true"] == pytest.approx(m["initial"] + 2.0, abs=1e-9)
    # figures were requested (--plots): one PNG per figure, and the report page
    from adaptrack.outputs.figures.registry import figure_names

    assert {p.name for p in out.glob("*.png")} == {f"{k}.png" for k in figure_names()}
    assert (out / "report.html").stat().st_size > 1_000_000


def test_trajectory_csv_layout(two_link_run):
    out, summary = two_link_run
    joints = ["shoulder", "elbow"]
    per_joint = [f"{kind}_{j}" for j in joints for kind in ("q", "dq", "q_d", "e", "s", "tau")]
    header, data = read_csv(out / "trajectory.csv")
    hats = [f"{name}_hat" for name in summary["parameters"]]
    assert header == ["time", *per_joint, *hats, "V"]
    assert data.shape == (1001, len(header))
    assert np.allclose(data[:, 0], np.arange(1001) * 1e-3, rtol=0, atol=1e-12)
    assert np.isfinite(data).all()
    col = {n: i for i, n in enumerate(header)}
    for j in joints:
        assert np.allclose(data[:, col[f"e_{j}"]], data[:, col[f"q_{j}"]] - data[:, col[f"q_d_{j}"]], atol=1e-12)
    # final estimates in the CSV are the summary's
    for name, p in summary["parameters"].items():
        assert data[-1, col[f"{name}_hat"]] == pytest.approx(p["final"], rel=1e-12, abs=1e-15)
    for baseline in ("computed_torque", "pd_gravity"):
        b_header, b_data = read_csv(out / f"trajectory_{baseline}.csv")
        assert b_header == ["time", *per_joint, "V"], baseline
        assert b_data.shape[0] == 1001
        assert np.isnan(b_data[:, -1]).all(), "V is empty for a non-adaptive controller"
    assert not (out / "lesson_results.csv").exists()


# ----------------------------------------------------------------------------------------------
# show, robots, --set
# ----------------------------------------------------------------------------------------------


def test_show_prints_every_default(capsys):
    code, out, err = run_in_process(["show", SCENARIOS / "lesson.yaml"], capsys)
    assert code == 0, err
    shown = YAML(typ="safe").load(out)
    assert shown["simulation"]["integrator"] == "rk4"
    assert shown["simulation"]["dt"] == 0.001
    assert shown["controller"]["adaptation"]["law"] == "gradient"
    assert shown["controller"]["initial_estimates"]["source"] == "nominal"
    assert shown["controller"]["initial_estimates"]["scale"] == 1.0
    assert shown["outputs"]["plots"] == ["tracking", "estimates"]  # the lesson's own two (default: none)
    assert shown["outputs"]["report"] is True
    assert Path(shown["outputs"]["folder"]).resolve() == (Path.cwd() / "out" / "lesson").resolve()  # as it resolves
    assert "null" not in out and "plant" in shown and "integrator" not in shown["plant"]  # no MuJoCo options
    assert shown["payloads"] == [] and shown["compare"] == [] and shown["seed"] == 0
    assert shown["robot"]["initial_q"] == [0.0]
    resolved = shown["resolved"]
    assert resolved["adapted_parameters"] == ["J", "b", "h"]
    assert resolved["joints"] == ["joint"]
    assert Path(resolved["urdf"]).is_absolute()
    assert "integrator: rk4" in out


def test_show_applies_overrides(capsys):
    code, out, err = run_in_process(
        ["show", SCENARIOS / "ur5_payload.yaml", "--set", "payloads.0.mass=3.5", "--set", "simulation.dt=5e-4"], capsys
    )
    assert code == 0, err
    shown = YAML(typ="safe").load(out)
    assert shown["payloads"][0]["mass"] == 3.5
    assert shown["simulation"]["dt"] == 0.0005
    assert shown["payloads"][0]["attach"] == 0.0 and "detach" not in shown["payloads"][0]  # never detached
    assert shown["controller"]["parameterization"]["body"] == "wrist_3_link" and "null" not in out
    assert len(shown["resolved"]["adapted_parameters"]) == 10


def test_show_fills_the_mujoco_plants_defaults(capsys):
    code, out, err = run_in_process(["show", SCENARIOS / "panda_payload.yaml", "--set", "plant.engine=mujoco"], capsys)
    assert code == 0, err
    plant = YAML(typ="safe").load(out)["plant"]
    assert plant["integrator"] == "implicitfast" and plant["timestep"] == 0.001
    assert plant["ctrlrange"] is False and plant["contacts"] is False and "null" not in out  # as plant.saturation


def test_robots_lists_the_arms_with_their_dof(capsys):
    code, out, err = run_in_process(["robots"], capsys)
    assert code == 0, err
    rows = {line.split()[0]: line.split()[1] for line in out.splitlines()[1:] if line.strip()}
    assert rows["ur5"] == "6"
    assert rows["panda"] == "7"
    assert rows["lesson_link"] == "1"
    assert rows["two_link_planar"] == "2"


def test_console_script(tmp_path: Path):
    exe = shutil.which("adaptrack") or str(Path(sys.executable).parent / "adaptrack")
    if not os.path.exists(exe):
        pytest.skip("the adaptrack console script is not on PATH")
    proc = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith("adaptrack "), proc.stderr
    proc = subprocess.run(
        [exe, "check", str(SCENARIOS / "lesson.yaml")], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr
    assert "ok (lesson_link, 1 DOF; controllers: slotine_li)" in proc.stdout


def test_set_payload_mass_changes_the_summary(tmp_path: Path, capsys, panda_run):
    _, base = panda_run
    out = tmp_path / "out"
    code, _, err = run_in_process(
        [
            "run",
            SCENARIOS / "panda_payload.yaml",
            "--out",
            out,
            "--no-plots",
            "--quiet",
            "--set",
            "simulation.duration=0.3",
            "--set",
            "payloads.0.mass=3.5",
        ],
        capsys,
    )
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["payloads"][0]["mass"] == 3.5
    assert summary["scenario_sha256"] != base["scenario_sha256"]
    true_now = summary["parameters"]["panda_link7.m"]["true"]
    true_before = base["parameters"]["panda_link7.m"]["true"]
    assert true_now - true_before == pytest.approx(1.5, abs=1e-9), "the plant carries the heavier box"
    assert summary["parameters"]["panda_link7.m"]["initial"] == base["parameters"]["panda_link7.m"]["initial"]


# ----------------------------------------------------------------------------------------------
# docs/scenarios.md stays in step with the schema
# ----------------------------------------------------------------------------------------------

DOCS = REPO / "docs" / "scenarios.md"


def test_docs_example_is_a_valid_scenario(tmp_path: Path, capsys):
    text = DOCS.read_text()
    blocks = text.split("```yaml\n")[1:]
    example = next(b.split("```")[0] for b in blocks if "robot:" in b)
    path = tmp_path / "example.yaml"
    path.write_text(example)
    code, out, err = run_in_process(["check", path], capsys)
    assert code == 0, err
    assert "ok (ur5, 6 DOF; controllers: slotine_li, computed_torque)" in out


def test_docs_mention_every_field_and_allowed_value():
    import typing

    from pydantic import BaseModel

    from adaptrack.scenario import controller_schema as control, schema

    text = DOCS.read_text()
    models = [
        schema.Scenario,
        schema.RobotSpec,
        schema.PayloadSpec,
        schema.ShapeSpec,
        control.ControllerSpec,
        control.GainsSpec,
        control.RelativeGain,
        control.ParameterizationSpec,
        control.AdaptationSpec,
        control.GammaGroups,
        control.InitialEstimates,
        schema.TrajectorySpec,
        schema.SineTerm,
        schema.SimulationSpec,
        schema.OutputsSpec,
    ]
    missing = []

    def literals(annotation):
        if typing.get_origin(annotation) is typing.Literal:
            yield from typing.get_args(annotation)
        for arg in typing.get_args(annotation):
            yield from literals(arg)

    for model in models:
        assert issubclass(model, BaseModel)
        for name, info in model.model_fields.items():
            name = info.alias or name  # as a scenario writes it (initial_estimates.from)
            if f"`{name}`" not in text and f"`{name}:" not in text and f"{name}:" not in text:
                missing.append(f"{model.__name__}.{name}")
            for value in literals(info.annotation):
                if f"`{value}`" not in text:
                    missing.append(f"{model.__name__}.{name} = {value!r}")
    assert not missing, f"not documented in docs/scenarios.md: {missing}"
