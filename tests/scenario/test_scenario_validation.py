"""Malformed scenarios through the real command line: one clear line, exit code 2, nothing written.

Every case starts from a bundled scenario loaded as plain data, breaks one thing, writes the
result to a temporary YAML file and runs ``adaptrack run FILE --out OUT`` (in-process through
:func:`adaptrack.cli.main.main` for speed, a handful also as a subprocess to prove that no
traceback reaches the terminal). Each case asserts

* exit code 2;
* stderr is exactly one line, starting with ``adaptrack: error:``, naming the file and the
  dotted field path, plus the case's expected words (allowed values, "did you mean", ...);
* no ``Traceback`` anywhere, nothing on stdout;
* the output folder does not exist (or is empty) afterwards.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from ruamel.yaml import YAML

from adaptrack.cli.main import main

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------


def _yaml() -> YAML:
    yaml = YAML(typ="safe")  # YAML 1.2, like adaptrack itself
    yaml.default_flow_style = None
    return yaml


def load_base(name: str) -> dict:
    """A bundled scenario as plain data (``two_link_payload``: two_link plus a payload on ``tool``)."""
    if name == "two_link_payload":
        data = load_base("two_link")
        data["payloads"] = [
            {
                "name": "box",
                "frame": "tool",
                "mass": 0.5,
                "com": [0.0, 0.0, 0.02],
                "shape": {"box": [0.05, 0.05, 0.05]},
                "attach": 1.0,
                "detach": 5.0,
            }
        ]
        return data
    return _yaml().load((SCENARIOS / f"{name}.yaml").read_text())


def dump(data, path: Path) -> Path:
    with open(path, "w") as handle:
        _yaml().dump(data, handle)
    return path


def _walk(data, dotted: str):
    node = data
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = node[int(part)] if isinstance(node, list) else node[part]
    return node, parts[-1]


def set_(dotted: str, value) -> Callable[[dict], None]:
    def mutate(data):
        node, last = _walk(data, dotted)
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return mutate


def del_(dotted: str) -> Callable[[dict], None]:
    def mutate(data):
        node, last = _walk(data, dotted)
        del node[int(last) if isinstance(node, list) else last]

    return mutate


def rename(dotted: str, new_key: str) -> Callable[[dict], None]:
    def mutate(data):
        node, last = _walk(data, dotted)
        node[new_key] = node.pop(last)

    return mutate


def chain(*mutations) -> Callable[[dict], None]:
    def mutate(data):
        for m in mutations:
            m(data)

    return mutate


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """``adaptrack.cli.main.main(argv)`` in-process: (exit code, stdout, stderr)."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_bad_input(
    code: int, out: str, err: str, path: Path | str, field_path: str | None, expect: list[str], out_dir: Path | None
) -> str:
    """The common contract of a rejected input; returns the message line."""
    assert "Traceback" not in out + err, err
    assert code == 2, f"exit code {code}, stderr: {err}"
    lines = err.strip("\n").splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    line = lines[0]
    assert line.startswith("adaptrack: error: "), line
    assert str(path) in line, f"file path {path} not in: {line}"
    if field_path is not None:
        # "<file>:<line>: <field>: message" or "<file>: <field>: message"
        assert f": {field_path}: " in line or f": {field_path} " in line, f"field '{field_path}' not in: {line}"
    for word in expect:
        assert word in line, f"'{word}' not in: {line}"
    if out_dir is not None:
        assert not out_dir.exists() or not any(out_dir.iterdir()), f"{out_dir} was written"
    return line


# ----------------------------------------------------------------------------------------------
# the cases
# ----------------------------------------------------------------------------------------------


@dataclass
class Case:
    id: str
    base: str
    mutate: Callable[[dict], None]
    field: str | None
    expect: list[str] = field(default_factory=list)


def _inertia(values) -> Callable[[dict], None]:
    return chain(del_("payloads.0.shape"), set_("payloads.0.inertia", values))


CASES = [
    # --- unknown keys, at several levels, with "did you mean" ---------------------------------
    Case(
        "unknown-top-level",
        "two_link",
        rename("controller", "controler"),
        "controler",
        ["unknown key", "did you mean 'controller'?", "allowed: compare, controller"],
    ),
    Case(
        "unknown-top-level-2",
        "two_link",
        rename("simulation", "simulaton"),
        "simulaton",
        ["did you mean 'simulation'?"],
    ),
    Case(
        "unknown-gains-Kd",
        "two_link",
        rename("controller.gains.K_D", "Kd"),
        "controller.gains.Kd",
        ["unknown key", "did you mean 'K_D'?", "allowed: K_D, K_p, K_v, Lambda"],
    ),
    Case(
        "unknown-durration",
        "two_link",
        rename("simulation.duration", "durration"),
        "simulation.durration",
        [
            "did you mean 'duration'?",
            "allowed: adaptation_integrator, control_rate, dt, duration, gravity, integrator, max_samples, mode",
        ],
    ),
    Case("unknown-robot-key", "two_link", set_("robot.nme", "x"), "robot.nme", ["did you mean 'name'?"]),
    Case(
        "unknown-payload-key",
        "two_link_payload",
        set_("payloads.0.masss", 1.0),
        "payloads.0.masss",
        ["did you mean 'mass'?"],
    ),
    Case(
        "unknown-bandwidth-key",
        "ur5_payload",
        set_("controller.gains.K_D", {"bandwith": 20.0}),
        "controller.gains.K_D.bandwith",
        ["did you mean 'bandwidth'?"],
    ),
    Case(
        "unknown-sine-key",
        "two_link",
        set_("trajectory.sines.0.0.amp", 1.0),
        "trajectory.sines.0.0.amp",
        ["unknown key", "allowed: amplitude, omega, phase"],
    ),
    # --- missing sections and fields ------------------------------------------------------------
    Case("missing-controller", "two_link", del_("controller"), "controller", ["required field is missing"]),
    Case("missing-trajectory", "two_link", del_("trajectory"), "trajectory", ["required field is missing"]),
    Case("missing-robot", "two_link", del_("robot"), "robot", ["required field is missing"]),
    Case("missing-gains", "two_link", del_("controller.gains"), "controller.gains", ["required field is missing"]),
    Case(
        "missing-duration",
        "two_link",
        del_("simulation.duration"),
        "simulation.duration",
        ["required field is missing"],
    ),
    Case(
        "missing-payload-frame",
        "two_link_payload",
        del_("payloads.0.frame"),
        "payloads.0.frame",
        ["required field is missing"],
    ),
    Case("robot-neither-name-nor-urdf", "two_link", set_("robot", {}), "robot", ["exactly one of 'name' or 'urdf'"]),
    Case(
        "robot-both-name-and-urdf",
        "two_link",
        set_("robot.urdf", "arm.urdf"),
        "robot",
        ["exactly one of 'name' or 'urdf'"],
    ),
    # --- wrong types ----------------------------------------------------------------------------
    Case(
        "dt-string",
        "two_link",
        set_("simulation.dt", "fast"),
        "simulation.dt",
        ["must be a number, got a string", "'fast'"],
    ),
    Case("dt-list", "two_link", set_("simulation.dt", [1e-3]), "simulation.dt", ["valid number", "[0.001]"]),
    Case("dt-boolean", "two_link", set_("simulation.dt", True), "simulation.dt", ["must be a number"]),
    # Booleans are never numbers, in lists and gain shorthands too (pydantic alone takes them as 1/0).
    Case(
        "Lambda-boolean",
        "two_link",
        set_("controller.gains.Lambda", True),
        "controller.gains.Lambda",
        ["must be a number", "boolean"],
    ),
    Case(
        "com-boolean",
        "two_link_payload",
        set_("payloads.0.com", [True, 0.0, 0.0]),
        "payloads.0.com.0",
        ["must be a number", "boolean"],
    ),
    Case(
        "offsets-boolean",
        "two_link",
        set_("trajectory.offsets", [False, 0.0]),
        "trajectory.offsets.0",
        ["must be a number", "boolean"],
    ),
    Case(
        "mass-string",
        "two_link_payload",
        set_("payloads.0.mass", "heavy"),
        "payloads.0.mass",
        ["must be a number, got a string", "'heavy'"],
    ),
    Case("mass-list", "two_link_payload", set_("payloads.0.mass", [1.0, 2.0]), "payloads.0.mass", ["valid number"]),
    Case(
        "Lambda-string",
        "two_link",
        set_("controller.gains.Lambda", "six"),
        "controller.gains.Lambda",
        ["must be a number, got a string", "'six'"],
    ),
    Case(
        "locked-joints-string", "two_link", set_("robot.locked_joints", "elbow"), "robot.locked_joints", ["valid list"]
    ),
    Case("payloads-mapping", "two_link_payload", set_("payloads", {"frame": "tool"}), "payloads", ["valid list"]),
    Case("seed-fraction", "two_link", set_("seed", 1.5), "seed", ["valid integer"]),
    # --- simulation ranges ----------------------------------------------------------------------
    Case("dt-negative", "two_link", set_("simulation.dt", -1e-3), "simulation.dt", ["greater than 0", "-0.001"]),
    Case("dt-zero", "two_link", set_("simulation.dt", 0.0), "simulation.dt", ["greater than 0"]),
    Case("dt-too-large", "two_link", set_("simulation.dt", 0.5), "simulation.dt", ["less than or equal to 0.1"]),
    Case("dt-nan", "two_link", set_("simulation.dt", float("nan")), "simulation.dt", ["must be finite"]),
    Case("duration-negative", "two_link", set_("simulation.duration", -1.0), "simulation.duration", ["greater than 0"]),
    Case(
        "duration-too-long",
        "two_link",
        set_("simulation.duration", 1e5),
        "simulation.duration",
        ["less than or equal to 3600"],
    ),
    Case(
        "integrator-unknown",
        "two_link",
        set_("simulation.integrator", "euler"),
        "simulation.integrator",
        ["allowed values: 'rk4'"],
    ),
    # --- robot ----------------------------------------------------------------------------------
    Case(
        "robot-unknown-name",
        "two_link",
        set_("robot.name", "pand"),
        "robot.name",
        ["unknown robot 'pand'", "panda", "ur5", "two_link_planar", "lesson_link"],
    ),
    Case(
        "urdf-not-found",
        "two_link",
        chain(del_("robot.name"), set_("robot.urdf", "nowhere/arm.urdf")),
        "robot.urdf",
        ["URDF file not found", "nowhere/arm.urdf"],
    ),
    Case(
        "locked-joint-unknown",
        "panda_payload",
        set_("robot.locked_joints", ["panda_finger_joint9"]),
        "robot.locked_joints",
        ["unknown joint 'panda_finger_joint9'", "panda_joint1", "panda_finger_joint2"],
    ),
    Case(
        "lock-position-not-locked",
        "panda_payload",
        set_("robot.lock_positions", {"panda_joint1": 0.1}),
        "robot.lock_positions",
        ["unknown locked joint 'panda_joint1'", "panda_finger_joint1"],
    ),
    Case(
        "end-effector-unknown",
        "two_link",
        set_("robot.end_effector", "tol"),
        "robot.end_effector",
        ["unknown frame 'tol'", "tool_mount", "tool"],
    ),
    Case(
        "initial-q-wrong-length",
        "two_link",
        set_("robot.initial_q", [0.1, 0.2, 0.3]),
        "robot.initial_q",
        ["expected 2 values", "got 3"],
    ),
    Case(
        "initial-dq-wrong-length",
        "two_link",
        set_("robot.initial_dq", [0.0]),
        "robot.initial_dq",
        ["expected 2 values", "got 1"],
    ),
    # --- payloads -------------------------------------------------------------------------------
    Case(
        "payload-frame-unknown",
        "two_link_payload",
        set_("payloads.0.frame", "gripper"),
        "payloads.0.frame",
        ["unknown frame 'gripper'", "valid:", "upper_arm", "forearm", "tool"],
    ),
    Case("payload-mass-zero", "two_link_payload", set_("payloads.0.mass", 0.0), "payloads.0.mass", ["greater than 0"]),
    Case(
        "payload-mass-negative",
        "two_link_payload",
        set_("payloads.0.mass", -2.0),
        "payloads.0.mass",
        ["greater than 0", "-2"],
    ),
    Case(
        "payload-inertia-not-pd",
        "two_link_payload",
        _inertia([0.01, -0.01, 0.01]),
        "payloads.0.inertia",
        ["not positive definite"],
    ),
    Case(
        "payload-inertia-triangle",
        "two_link_payload",
        _inertia([0.01, 0.01, 0.05]),
        "payloads.0.inertia",
        ["triangle inequality"],
    ),
    Case(
        "payload-inertia-matrix-not-symmetric",
        "two_link_payload",
        _inertia([[0.01, 0.002, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]),
        "payloads.0.inertia",
        ["not symmetric"],
    ),
    Case(
        "payload-inertia-2x2",
        "two_link_payload",
        _inertia([[0.01, 0.0], [0.0, 0.01]]),
        "payloads.0.inertia",
        ["3 principal moments or a 3x3 matrix"],
    ),
    Case(
        "payload-inertia-ragged",
        "two_link_payload",
        _inertia([[0.01, 0, 0], [0, 0.01], [0, 0, 0.01]]),
        "payloads.0.inertia",
        ["3x3 matrix", "rows of different lengths"],
    ),
    Case(
        "payload-inertia-and-shape",
        "two_link_payload",
        set_("payloads.0.inertia", [0.01, 0.01, 0.01]),
        "payloads.0",
        ["exactly one of 'inertia' or 'shape'"],
    ),
    Case(
        "payload-neither-inertia-nor-shape",
        "two_link_payload",
        del_("payloads.0.shape"),
        "payloads.0",
        ["exactly one of 'inertia' or 'shape'"],
    ),
    Case(
        "shape-negative-size",
        "two_link_payload",
        set_("payloads.0.shape", {"box": [0.05, -0.05, 0.05]}),
        "payloads.0.shape.box.1",
        ["greater than 0"],
    ),
    Case(
        "shape-two-primitives",
        "two_link_payload",
        set_("payloads.0.shape", {"sphere": 0.05, "box": [0.1, 0.1, 0.1]}),
        "payloads.0.shape",
        ["exactly one of box, sphere, cylinder"],
    ),
    Case(
        "shape-cylinder-one-number",
        "two_link_payload",
        set_("payloads.0.shape", {"cylinder": [0.04]}),
        "payloads.0.shape.cylinder",
        ["at least 2 items"],
    ),
    Case(
        "payload-com-two-entries",
        "two_link_payload",
        set_("payloads.0.com", [0.0, 0.0]),
        "payloads.0.com",
        ["at least 3 items"],
    ),
    Case(
        "payload-detach-before-attach",
        "two_link_payload",
        chain(set_("payloads.0.attach", 5.0), set_("payloads.0.detach", 2.0)),
        "payloads.0",
        ["detach (2.0) must be after attach (5.0)"],
    ),
    Case(
        "payload-attach-after-end",
        "two_link_payload",
        chain(set_("payloads.0.attach", 30.0), set_("payloads.0.detach", None)),
        "payloads.0.attach",
        ["not before the end of the run", "20"],
    ),
    Case(
        "payload-attach-negative",
        "two_link_payload",
        set_("payloads.0.attach", -1.0),
        "payloads.0.attach",
        ["greater than or equal to 0"],
    ),
    Case(
        "payload-detach-nan",
        "two_link_payload",
        set_("payloads.0.detach", float("nan")),
        "payloads.0.detach",
        ["must be finite"],
    ),
    # --- gains ----------------------------------------------------------------------------------
    Case(
        "K_D-negative",
        "two_link",
        set_("controller.gains.K_D", [-1.0, 4.0]),
        "controller.gains.K_D",
        ["positive definite"],
    ),
    Case(
        "K_D-not-symmetric",
        "two_link",
        set_("controller.gains.K_D", [[12.0, 1.0], [0.0, 4.0]]),
        "controller.gains.K_D",
        ["symmetric"],
    ),
    Case(
        "K_D-wrong-size",
        "two_link",
        set_("controller.gains.K_D", [12.0, 4.0, 3.0]),
        "controller.gains.K_D",
        ["expected 2 diagonal entries, got 3"],
    ),
    Case(
        "K_D-matrix-wrong-size",
        "two_link",
        set_("controller.gains.K_D", [[1, 0, 0], [0, 1, 0], [0, 0, 1]]),
        "controller.gains.K_D",
        ["2x2 matrix", "(3, 3)"],
    ),
    Case(
        "K_D-ragged",
        "two_link",
        set_("controller.gains.K_D", [[1.0, 2.0], [3.0]]),
        "controller.gains.K_D",
        ["rows of equal length"],
    ),
    Case(
        "K_D-string",
        "two_link",
        set_("controller.gains.K_D", "high"),
        "controller.gains.K_D",
        ["must be a number, got a string", "'high'"],
    ),
    Case(
        "Lambda-zero",
        "two_link",
        set_("controller.gains.Lambda", 0.0),
        "controller.gains.Lambda",
        ["positive definite"],
    ),
    Case(
        "Lambda-nan",
        "two_link",
        set_("controller.gains.Lambda", float("nan")),
        "controller.gains.Lambda",
        ["must be finite"],
    ),
    Case(
        "bandwidth-zero",
        "ur5_payload",
        set_("controller.gains.K_D", {"bandwidth": 0.0}),
        "controller.gains.K_D.bandwidth",
        ["greater than 0"],
    ),
    Case(
        "bandwidth-negative",
        "ur5_payload",
        set_("controller.gains.K_D", {"bandwidth": -3.0}),
        "controller.gains.K_D.bandwidth",
        ["greater than 0"],
    ),
    Case(
        "gains-too-stiff-for-dt",
        "two_link",
        set_("controller.gains.K_D", [1e5, 1e5]),
        "controller.gains.K_D",
        ["fastest closed-loop mode lambda =", "RK4 is unstable at dt = 0.001 s", "use dt <=", "simulation.dt = 0.001"],
    ),
    Case(
        "bandwidth-too-stiff-for-dt",
        "two_link",
        chain(set_("controller.gains.K_D", {"bandwidth": 5000.0}), set_("controller.gains.Lambda", 6.0)),
        "controller.gains.K_D",
        ["RK4 is unstable at dt"],
    ),
    # --- controller -----------------------------------------------------------------------------
    Case(
        "controller-type-unknown",
        "two_link",
        set_("controller.type", "slotine"),
        "controller.type",
        ["got 'slotine'", "allowed values: 'slotine_li', 'fixed_model', 'computed_torque', 'pd_gravity' or 'pd'"],
    ),
    Case(
        "parameterization-kind-unknown",
        "two_link",
        set_("controller.parameterization.kind", "ful"),
        "controller.parameterization.kind",
        ["allowed values: 'full', 'payload_only', 'subset', 'lumped' or 'base'"],
    ),
    Case(
        "subset-unknown-parameter",
        "two_link",
        set_("controller.parameterization", {"kind": "subset", "parameters": ["forearm.m", "link1.m"]}),
        "controller.parameterization.parameters.1",
        ["unknown parameter 'link1.m'", "upper_arm.m", "forearm.m"],
    ),
    Case(
        "subset-without-parameters",
        "two_link",
        set_("controller.parameterization", {"kind": "subset"}),
        "controller.parameterization",
        ["kind 'subset' needs 'parameters'"],
    ),
    Case(
        "subset-repeated-parameter",
        "two_link",
        set_("controller.parameterization", {"kind": "subset", "parameters": ["forearm.m", "forearm.m"]}),
        "controller.parameterization",
        ["repeated"],
    ),
    Case(
        "parameters-for-full",
        "two_link",
        set_("controller.parameterization.parameters", ["forearm.m"]),
        "controller.parameterization",
        ["'parameters' only applies to kind 'subset'"],
    ),
    Case(
        "lumped-unknown-parameter",
        "lesson",
        set_("controller.parameterization.combinations.J", {"link.I_qq": 1.0}),
        "controller.parameterization.combinations.J.link.I_qq",
        ["unknown parameter 'link.I_qq'", "link.I_yy"],
    ),
    Case(
        "lumped-without-combinations",
        "lesson",
        del_("controller.parameterization.combinations"),
        "controller.parameterization",
        ["kind 'lumped' needs 'combinations'"],
    ),
    Case(
        "payload-only-without-payload",
        "two_link",
        set_("controller.parameterization", {"kind": "payload_only"}),
        "controller.parameterization.kind",
        ["'payload_only' needs a payload"],
    ),
    Case(
        "payload-only-unknown-body",
        "ur5_payload",
        set_("controller.parameterization.body", "wrist_9"),
        "controller.parameterization.body",
        ["unknown body 'wrist_9'", "wrist_3_link"],
    ),
    Case(
        "gamma-wrong-length",
        "lesson",
        set_("controller.adaptation.gamma", [1.0, 2.0]),
        "controller.adaptation.gamma",
        ["expected 3 diagonal entries, got 2", "adapted parameters: 3"],
    ),
    Case(
        "gamma-not-spd",
        "lesson",
        set_("controller.adaptation.gamma", [1.0, -2.0, 1.0]),
        "controller.adaptation.gamma",
        ["positive definite"],
    ),
    Case(
        "gamma-matrix-not-symmetric",
        "lesson",
        set_("controller.adaptation.gamma", [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]),
        "controller.adaptation.gamma",
        ["symmetric"],
    ),
    Case(
        "gamma-ragged",
        "lesson",
        set_("controller.adaptation.gamma", [[1, 2], [3]]),
        "controller.adaptation.gamma",
        ["rows of equal length"],
    ),
    Case(
        "gamma-unknown-group",
        "two_link",
        set_("controller.adaptation.gamma", {"mass": 2.0, "masses": 1.0}),
        "controller.adaptation.gamma.masses",
        ["neither a group", "did you mean 'mass'?", "first_moment"],
    ),
    Case(
        "gamma-group-missing",
        "two_link",
        set_("controller.adaptation.gamma", {"mass": 1.0}),
        "controller.adaptation.gamma",
        ["no gain for", "'first_moment' or 'default'"],
    ),
    Case(
        "gamma-group-zero",
        "two_link",
        set_("controller.adaptation.gamma", {"mass": 0.0, "default": 1.0}),
        "controller.adaptation.gamma.mass",
        ["greater than 0"],
    ),
    Case(
        "gamma-unknown-name",
        "lesson",
        set_("controller.adaptation.gamma", {"J": 1.0, "K": 1.0, "default": 1.0}),
        "controller.adaptation.gamma.K",
        ["adapted parameters: J, b, h"],
    ),
    Case(
        "gamma-name-negative",
        "lesson",
        set_("controller.adaptation.gamma", {"J": -1.0, "default": 1.0}),
        "controller.adaptation.gamma.J",
        ["greater than 0"],
    ),
    Case(
        "gamma-infinite",
        "lesson",
        set_("controller.adaptation.gamma", float("inf")),
        "controller.adaptation.gamma",
        ["must be finite"],
    ),
    Case(
        "adaptation-law-unknown",
        "lesson",
        set_("controller.adaptation.law", "sigma"),
        "controller.adaptation.law",
        ["allowed values: 'gradient'"],
    ),
    Case(
        "initial-estimate-unknown-name",
        "lesson",
        set_("controller.initial_estimates.values", {"J": 1.2, "B": 0.2}),
        "controller.initial_estimates.values.B",
        ["unknown adapted parameter 'B'", "valid: J, b, h"],
    ),
    Case(
        "initial-estimate-infinite",
        "lesson",
        set_("controller.initial_estimates.values.J", float("inf")),
        "controller.initial_estimates.values",
        ["must be finite"],
    ),
    Case(
        "initial-estimate-scale-zero",
        "two_link",
        set_("controller.initial_estimates.scale", 0.0),
        "controller.initial_estimates.scale",
        ["greater than 0"],
    ),
    # --- trajectory -----------------------------------------------------------------------------
    Case(
        "trajectory-type-unknown",
        "two_link",
        set_("trajectory.type", "sine"),
        "trajectory.type",
        ["allowed values: 'sines', 'quintic', 'setpoint' or 'fourier'"],
    ),
    Case(
        "sines-wrong-number-of-joints",
        "two_link",
        lambda d: d["trajectory"]["sines"].pop(),
        "trajectory.sines",
        ["one list of terms per joint (2), got 1"],
    ),
    Case(
        "sines-offsets-wrong-length",
        "two_link",
        set_("trajectory.offsets", [0.0]),
        "trajectory.offsets",
        ["expected 2 values, got 1"],
    ),
    Case(
        "sine-negative-omega",
        "two_link",
        set_("trajectory.sines.0.0.omega", -1.0),
        "trajectory.sines.0.0.omega",
        ["greater than or equal to 0"],
    ),
    Case(
        "quintic-times-not-increasing",
        "two_link",
        set_("trajectory", {"type": "quintic", "times": [0.0, 2.0, 1.0], "waypoints": [[0, 0], [1, 1], [0, 0]]}),
        "trajectory.times.2",
        ["strictly increasing", "got 1 after 2"],
    ),
    Case(
        "quintic-row-wrong-length",
        "two_link",
        set_("trajectory", {"type": "quintic", "times": [0.0, 1.0, 2.0], "waypoints": [[0, 0], [1, 1, 1], [0, 0]]}),
        "trajectory.waypoints.1",
        ["expected 2 values, got 3"],
    ),
    Case(
        "quintic-rows-vs-times",
        "two_link",
        set_("trajectory", {"type": "quintic", "times": [0.0, 1.0, 2.0], "waypoints": [[0, 0], [1, 1]]}),
        "trajectory.waypoints",
        ["expected 3 rows (one per time), got 2"],
    ),
    Case(
        "quintic-without-waypoints",
        "two_link",
        set_("trajectory", {"type": "quintic", "times": [0.0, 1.0]}),
        "trajectory",
        ["type 'quintic' needs 'waypoints'"],
    ),
    Case(
        "setpoint-wrong-length",
        "two_link",
        set_("trajectory", {"type": "setpoint", "position": [0.1]}),
        "trajectory.position",
        ["expected 2 values, got 1"],
    ),
    Case(
        "setpoint-with-sines",
        "two_link",
        set_("trajectory.type", "setpoint"),
        "trajectory",
        ["type 'setpoint' needs 'position'"],
    ),
    # --- compare / outputs ----------------------------------------------------------------------
    Case(
        "compare-unknown",
        "two_link",
        set_("compare", ["computed_torq"]),
        "compare.0",
        ["got 'computed_torq'", "allowed values: 'fixed_model', 'computed_torque', 'pd_gravity' or 'pd'"],
    ),
    Case(
        "compare-twice",
        "two_link",
        set_("compare", ["computed_torque", "computed_torque"]),
        "compare.1",
        ["listed twice"],
    ),
    Case(
        "lesson-csv-multi-dof", "two_link", set_("outputs", {"lesson_csv": True}), "outputs.lesson_csv", ["1-DOF robot"]
    ),
    Case(
        "lesson-csv-without-adaptation",
        "lesson",
        set_("controller.type", "computed_torque"),
        "outputs.lesson_csv",
        ["adaptive controller"],
    ),
    Case(
        "plots-unknown",
        "lesson",
        set_("outputs.plots", ["trackin"]),
        "outputs.plots.0",
        ["allowed values: 'tracking', 'error', 'lyapunov', 'torque', 'cartesian', 'estimates' or 'identification'"],
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_malformed_scenario(case: Case, tmp_path: Path, capsys):
    data = copy.deepcopy(load_base(case.base))
    case.mutate(data)
    path = dump(data, tmp_path / "scenario.yaml")
    out_dir = tmp_path / "out"
    code, out, err = run_cli(["run", str(path), "--out", str(out_dir), "--no-plots"], capsys)
    assert out == "", f"nothing should be printed before validation fails, got: {out}"
    assert_bad_input(code, out, err, path, case.field, case.expect, out_dir)


def test_there_are_at_least_forty_cases():
    assert len(CASES) >= 40


def test_check_reports_the_same_line_as_run(tmp_path: Path, capsys):
    """``check`` runs the same two validation passes as ``run``."""
    for case in (CASES[2], next(c for c in CASES if c.id == "payload-frame-unknown")):
        data = copy.deepcopy(load_base(case.base))
        case.mutate(data)
        path = dump(data, tmp_path / f"{case.id}.yaml")
        code_run, out_run, err_run = run_cli(["run", str(path), "--out", str(tmp_path / "o")], capsys)
        code_check, out_check, err_check = run_cli(["check", str(path)], capsys)
        assert code_check == code_run == 2
        assert err_check == err_run
        assert_bad_input(code_check, out_check, err_check, path, case.field, case.expect, None)


def test_error_line_gives_the_line_number(tmp_path: Path, capsys):
    """The message points at the line of the offending key in the file."""
    text = (SCENARIOS / "lesson.yaml").read_text().replace("  dt: 1e-3", "  dt: -1e-3")
    path = tmp_path / "lesson.yaml"
    path.write_text(text)
    line_no = next(i for i, line in enumerate(text.splitlines(), 1) if "dt: -1e-3" in line)
    code, out, err = run_cli(["run", str(path), "--out", str(tmp_path / "out")], capsys)
    line = assert_bad_input(code, out, err, path, "simulation.dt", ["greater than 0"], tmp_path / "out")
    assert line.startswith(f"adaptrack: error: {path}:{line_no}: simulation.dt:"), line


# ----------------------------------------------------------------------------------------------
# files that are not scenarios at all
# ----------------------------------------------------------------------------------------------

TEXT_CASES = [
    ("invalid-yaml-flow", "robot: {name: two_link_planar\ncontroller: [\n", 2, ["not valid YAML"]),
    ("invalid-yaml-indent", "robot:\n  name: two_link_planar\n   bad: 1\n", 3, ["not valid YAML"]),
    ("duplicate-key", "robot:\n  name: lesson_link\nrobot:\n  name: panda\n", 3, ["duplicate key"]),
    ("empty-file", "", None, ["must be a YAML mapping"]),
    ("only-comments", "# nothing here\n", None, ["must be a YAML mapping"]),
    ("top-level-list", "- robot\n- controller\n", None, ["must be a YAML mapping"]),
    ("top-level-scalar", "hello\n", None, ["must be a YAML mapping"]),
]


@pytest.mark.parametrize("name,text,line_no,expect", TEXT_CASES, ids=[c[0] for c in TEXT_CASES])
def test_not_a_scenario(name, text, line_no, expect, tmp_path: Path, capsys):
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    code, out, err = run_cli(["run", str(path), "--out", str(tmp_path / "out")], capsys)
    line = assert_bad_input(code, out, err, path, None, expect, tmp_path / "out")
    if line_no is not None:
        assert f"{path}:{line_no}:" in line, f"line {line_no} not named: {line}"


def test_file_does_not_exist(tmp_path: Path, capsys):
    path = tmp_path / "missing.yaml"
    code, out, err = run_cli(["run", str(path), "--out", str(tmp_path / "out")], capsys)
    assert_bad_input(code, out, err, path, None, ["cannot read scenario file", "No such file"], tmp_path / "out")


def test_a_folder_is_not_a_scenario(tmp_path: Path, capsys):
    code, out, err = run_cli(["check", str(tmp_path)], capsys)
    assert_bad_input(code, out, err, tmp_path, None, ["cannot read scenario file"], None)


# ----------------------------------------------------------------------------------------------
# --set
# ----------------------------------------------------------------------------------------------

SET_CASES = [
    ("set-no-equals", "simulation.dt", None, ["--set 'simulation.dt'", "expected key=value"]),
    ("set-empty-key", "=3", None, ["empty key"]),
    ("set-unknown-key", "controller.gains.Kd=3", "controller.gains.Kd", ["did you mean 'K_D'?"]),
    ("set-unknown-section", "simulaton.dt=1e-4", "simulaton", ["did you mean 'simulation'?"]),
    ("set-into-a-number", "simulation.dt.x=3", None, ["--set simulation.dt.x", "not a mapping"]),
    (
        "set-index-of-missing-list",
        "payloads.0.mass=3",
        None,
        ["--set payloads.0.mass", "'payloads' is not in the scenario"],
    ),
    ("set-index-out-of-range", "trajectory.sines.5=[]", None, ["not a valid list index", "1 entries"]),
    ("set-bad-value", "simulation.dt=[1", None, ["--set simulation.dt", "not valid YAML"]),
    ("set-bad-type", "simulation.duration=long", "simulation.duration", ["must be a number, got a string", "'long'"]),
    ("set-bad-range", "simulation.dt=-1", "simulation.dt", ["greater than 0"]),
]


@pytest.mark.parametrize("name,override,field_path,expect", SET_CASES, ids=[c[0] for c in SET_CASES])
def test_bad_override(name, override, field_path, expect, tmp_path: Path, capsys):
    path = SCENARIOS / "lesson.yaml"
    out_dir = tmp_path / "out"
    code, out, err = run_cli(["run", str(path), "--out", str(out_dir), "--set", override], capsys)
    assert_bad_input(code, out, err, path, field_path, expect, out_dir)


# ----------------------------------------------------------------------------------------------
# numbers as YAML 1.2 reads them
# ----------------------------------------------------------------------------------------------


def test_exponent_notation_is_a_number(tmp_path: Path, capsys):
    """``dt: 1e-3`` (a string for PyYAML's YAML 1.1) is the number 0.001."""
    text = (SCENARIOS / "two_link.yaml").read_text()
    assert "dt: 1e-3" in text
    text = text.replace("duration: 20.0", "duration: 2e-1").replace("compare: [computed_torque, pd_gravity]", "")
    path = tmp_path / "two_link.yaml"
    path.write_text(text)
    code, out, err = run_cli(["show", str(path)], capsys)
    assert code == 0, err
    shown = _yaml().load(out)
    assert shown["simulation"]["dt"] == 0.001
    assert shown["simulation"]["duration"] == 0.2
    code, out, err = run_cli(
        ["run", str(path), "--out", str(tmp_path / "out"), "--no-plots", "--quiet", "--set", "simulation.dt=5e-4"],
        capsys,
    )
    assert code == 0, err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["simulation"]["dt"] == 5e-4
    assert summary["simulation"]["duration"] == 0.2


# ----------------------------------------------------------------------------------------------
# through a real process: no traceback reaches the terminal
# ----------------------------------------------------------------------------------------------

SUBPROCESS_CASES = ["unknown-gains-Kd", "payload-frame-unknown", "gains-too-stiff-for-dt", "K_D-ragged", "gamma-ragged"]


def test_malformed_through_a_subprocess(tmp_path: Path):
    env = {**os.environ, "PYTHONWARNINGS": "default"}
    by_id = {c.id: c for c in CASES}
    for case_id in SUBPROCESS_CASES:
        case = by_id[case_id]
        data = copy.deepcopy(load_base(case.base))
        case.mutate(data)
        path = dump(data, tmp_path / f"{case_id}.yaml")
        out_dir = tmp_path / f"out_{case_id}"
        proc = subprocess.run(
            [sys.executable, "-m", "adaptrack.cli.main", "run", str(path), "--out", str(out_dir)],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp_path,
            timeout=120,
        )
        assert proc.stdout == ""
        assert_bad_input(proc.returncode, proc.stdout, proc.stderr, path, case.field, case.expect, out_dir)
    # and a file that is not YAML, and one that does not exist
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [unclosed\n")
    for path, expect in ((bad, ["not valid YAML"]), (tmp_path / "nope.yaml", ["cannot read scenario file"])):
        proc = subprocess.run(
            [sys.executable, "-m", "adaptrack.cli.main", "check", str(path)],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp_path,
            timeout=120,
        )
        assert_bad_input(proc.returncode, proc.stdout, proc.stderr, path, None, expect, None)
