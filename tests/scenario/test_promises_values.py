"""Promise: every bad value is exit 2 with one located line (issue 23, item 7).

Finite numbers that overflow the computation (1e300 in a frequency, a velocity, a gain, a
centre of mass; a lumped coefficient whose inverse overflows; a denormal MuJoCo step) are refused
with their field and the limit, before the step check's eigenvalues would fail on a NaN
Jacobian; so are a zero URDF axis, a model URDF that moves another way under the same joint
names, a diagnostics window longer than the run (before anything is allocated), a float where
an integer belongs, an empty lumped name; the URDF parser's own messages on stderr are folded
into adaptrack's one line; a ``model:`` that is none of its forms lists every form, and no
schema class name leaks into a message.

The harness is the hostile-input one (``tests/scenario/test_hostile_inputs.py``): ``main()`` in this
process, exit 2, exactly one stderr line starting ``adaptrack: error:`` holding the expected
words, no traceback, the folder unchanged.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_hostile_inputs import (
    BASE,
    CHECK,
    RUN,
    TWO_LINK_URDF,
    Case,
    _build,
    _snapshot,
    _sub,
    _urdf,
    run_cli,
)

LUMPED = (
    "  parameterization:\n    kind: lumped\n    combinations:\n"
    "      {first}: {{upper_arm.m: {coefficient}}}\n      b: {{forearm.m: 1.0}}"
)


def _lumped(first: str = "a", coefficient: str = "1.0") -> str:
    return _sub("  parameterization:\n    kind: full", LUMPED.format(first=first, coefficient=coefficient))


def _model_urdf(folder: Path) -> None:
    """``model.urdf``: the arm with its elbow prismatic, under the same joint names."""
    text = TWO_LINK_URDF.read_text()
    old = '<joint name="elbow" type="revolute">'
    assert old in text
    (folder / "model.urdf").write_text(text.replace(old, '<joint name="elbow" type="prismatic">'))


CASES = [
    # --- finite numbers that overflow the computation: refused with their field ---------------
    Case(
        "omega-1e300",
        RUN,
        ["trajectory.sines.0.0.omega", "at most", "1e+300"],
        scenario=_sub("amplitude: 0.5, omega: 1.0", "amplitude: 0.5, omega: 1e300"),
    ),
    Case(
        "omega-1e300-check",
        CHECK,
        ["trajectory.sines.0.0.omega", "at most"],
        scenario=_sub("amplitude: 0.5, omega: 1.0", "amplitude: 0.5, omega: 1e300"),
    ),
    Case(
        "initial-dq-1e300",
        RUN,
        ["robot.initial_dq", "at most", "1e+300"],
        scenario=_sub("urdf: arm.urdf", "urdf: arm.urdf\n  initial_dq: [1e300, 0.0]"),
    ),
    Case(
        "initial-q-nan",
        CHECK,
        ["robot.initial_q", "finite"],
        scenario=_sub("urdf: arm.urdf", "urdf: arm.urdf\n  initial_q: [.nan, 0.0]"),
    ),
    Case(
        "lambda-1e300",
        RUN,
        ["controller.gains.Lambda", "at most", "1e+300"],
        scenario=_sub("Lambda: [6.0, 6.0]", "Lambda: [1e300, 6.0]"),
    ),
    Case(
        "k-d-1e300", CHECK, ["controller.gains.K_D", "at most"], scenario=_sub("K_D: [12.0, 4.0]", "K_D: [1e300, 4.0]")
    ),
    Case(
        "payload-com-1e300",
        RUN,
        ["payloads.0.com", "at most", "1e+300"],
        scenario=BASE + "payloads:\n  - {frame: forearm, mass: 1.0, com: [1e300, 0, 0], shape: {sphere: 0.05}}\n",
    ),
    Case(
        "lumped-coefficient-1e-308",
        RUN,
        ["controller.parameterization.combinations", "a.upper_arm.m", "1e-308"],
        scenario=_lumped(coefficient="1e-308"),
    ),
    Case(
        "plant-coulomb-1e300", CHECK, ["plant.coulomb", "at most"], scenario=BASE + "plant: {coulomb: [1e300, 0.0]}\n"
    ),
    Case(
        "sensor-noise-1e300",
        RUN,
        ["plant.sensor_noise.q", "at most"],
        scenario=BASE + "plant: {sensor_noise: {q: 1e300}}\n",
    ),
    Case(
        "mujoco-timestep-denormal",
        CHECK,
        ["plant.timestep", "MuJoCo steps"],
        scenario=BASE + "plant: {engine: mujoco, timestep: 5e-324}\n",
    ),
    # --- URDF content --------------------------------------------------------------------------
    Case(
        "urdf-axis-zero",
        RUN,
        ["robot.urdf", "joint 'shoulder'", "zero vector"],
        urdf=_urdf('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'),
    ),
    Case(
        "urdf-axis-zero-check",
        CHECK,
        ["joint 'shoulder'", "zero vector"],
        urdf=_urdf('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'),
    ),
    Case(
        "urdf-axis-word",
        CHECK,
        ["joint 'shoulder'", "three finite numbers"],
        urdf=_urdf('<axis xyz="0 1 0"/>', '<axis xyz="0 one 0"/>'),
    ),
    Case(
        "model-urdf-prismatic-elbow",
        CHECK,
        ["controller.model.urdf", "joint 'elbow'", "prismatic", "revolute"],
        scenario=_sub("type: slotine_li", "type: slotine_li\n  model: {urdf: model.urdf}"),
        setup=_model_urdf,
    ),
    Case(
        "urdf-missing-child-link",
        RUN,
        ["robot.urdf", "child link [nowhere] of joint [elbow] not found"],
        urdf=_urdf('<child link="forearm"/>', '<child link="nowhere"/>'),
    ),
    # --- outputs -------------------------------------------------------------------------------
    Case(
        "diagnostics-window-1e5",
        RUN,
        ["outputs.diagnostics_window", "longer than the run"],
        scenario=BASE + "outputs: {diagnostics_window: 1e5}\n",
    ),
    Case(
        "diagnostics-window-1e5-check",
        CHECK,
        ["outputs.diagnostics_window", "simulation.duration"],
        scenario=BASE + "outputs: {diagnostics_window: 1e5}\n",
    ),
    Case("every-float", CHECK, ["outputs.every", "integer"], scenario=BASE + "outputs: {every: 2.0}\n"),
    Case(
        "lumped-empty-name",
        RUN,
        ["controller.parameterization.combinations", "name must not be empty"],
        scenario=_lumped(first="''"),
    ),
    # --- messages that list what is allowed, in the field's own words ---------------------------
    Case(
        "model-scaled-as-a-string",
        CHECK + ["--set", "controller.model=scaled 0.8"],
        ["controller.model", "'nominal'", "'true'", "{scaled: f}", "{perturbed:", "{urdf: PATH}"],
    ),
    Case(
        "model-perturbed-not-a-mapping",
        CHECK + ["--set", "controller.model={perturbed: 0.3}"],
        ["controller.model.perturbed", "relative", "seed"],
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_value_is_one_located_line_exit_2(case: Case, tmp_path: Path, monkeypatch, capsys):
    folder = tmp_path / "work"
    folder.mkdir()
    _build(case, folder)
    monkeypatch.chdir(folder)
    before = _snapshot(folder)
    code, out, err = run_cli(case.args, capsys)
    lines = err.strip().splitlines()
    assert "Traceback" not in err and "Traceback" not in out, err
    assert code == 2, f"exit {code}; stderr: {err}"
    assert len(lines) == 1, f"expected one stderr line, got {len(lines)}:\n{err}"
    assert lines[0].startswith("adaptrack: error: "), lines[0]
    for word in case.expect:
        assert word in lines[0], f"{word!r} not in: {lines[0]}"
    assert "LinAlgError" not in err and "OverflowError" not in err
    assert "Spec" not in lines[0], f"a schema class name leaked: {lines[0]}"
    assert _snapshot(folder) == before, "files were created or changed"


def test_urdf_parser_chatter_is_one_line_in_a_fresh_process(tmp_path: Path):
    """urdfdom writes to file descriptor 2 itself (not sys.stderr): only a real process shows it."""
    _build(Case("p", CHECK, [], urdf=_urdf('<child link="forearm"/>', '<child link="nowhere"/>')), tmp_path)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2] / "src"))
    done = subprocess.run(
        [sys.executable, "-m", "adaptrack", "check", "scenario.yaml"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1, done.stderr
    assert "child link [nowhere] of joint [elbow] not found" in done.stderr
    assert "model.cpp" not in done.stderr


def test_values_at_the_limits_are_accepted(tmp_path: Path, monkeypatch, capsys):
    """The limits refuse only the absurd: values at them reach the checks of the computation.

    (A 1e6 rad/s sine from a 1e6 rad/s start is then refused by the step check, as it should
    be: with its own reason, not with a magnitude limit.)
    """
    scenario = _sub("amplitude: 0.5, omega: 1.0", "amplitude: 0.5, omega: 1e6").replace(
        "urdf: arm.urdf", "urdf: arm.urdf\n  initial_dq: [1e6, 0.0]"
    )
    _build(Case("limits", CHECK, [], scenario=scenario), tmp_path)
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(CHECK, capsys)
    assert code == 2 and "at most" not in err and "RK4 is unstable" in err, err
    _build(Case("window", CHECK, [], scenario=BASE + "outputs: {diagnostics_window: 0.05, every: 2}\n"), tmp_path)
    code, _, err = run_cli(CHECK, capsys)
    assert code == 0, err
    _build(Case("lumped", CHECK, [], scenario=_lumped(coefficient="1e-6")), tmp_path)
    code, _, err = run_cli(CHECK, capsys)
    assert code == 0, err
