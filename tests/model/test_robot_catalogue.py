"""Every arm that ``adaptrack robots`` lists loads, and runs, or is listed with its reason.

For each loadable arm a generated scenario holds a set-point with Slotine-Li on the exact
model (all parameters, estimates = truth): the controller then cancels the dynamics exactly,
so the tracking error must stay at rounding level. That exercises loading, locking, the
regressor and the plant of every listed arm through the same path as ``adaptrack run``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.cli.main import main
from adaptrack.errors import NameNotFound
from adaptrack.model.robots import available_robots, example_robot_data_dir, finite_joint_limits, load_robot
from adaptrack.scenario.files import load_scenario
from adaptrack.scenario.runner import prepare

ARMS = available_robots()
LOADABLE = [info.name for info in ARMS if info.status == "ok"]
REJECTED = [info for info in ARMS if info.status != "ok"]


def test_the_listing_is_the_cli_table(capsys):
    assert main(["robots"]) == 0
    rows = [line.split() for line in capsys.readouterr().out.splitlines()[1:]]
    assert [r[0] for r in rows] == [info.name for info in ARMS]
    for row, info in zip(rows, ARMS):
        assert row[1] == (str(info.dof) if info.status == "ok" else "-")


@pytest.mark.parametrize("name", LOADABLE)
def test_every_listed_arm_holds_a_setpoint_on_its_exact_model(name, tmp_path):
    robot = load_robot(name)
    assert robot.nv == next(i.dof for i in ARMS if i.name == name) > 0
    lower, upper, _ = finite_joint_limits(robot.model, 1.0)
    setpoint = 0.5 * (lower + upper)
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"""
robot: {{name: {name}}}
controller:
  type: slotine_li
  gains: {{Lambda: 5.0, K_D: {{bandwidth: 10.0}}}}
  parameterization: {{kind: full}}
  adaptation: {{law: gradient, gamma: 0.1}}
trajectory: {{type: setpoint, position: {[float(x) for x in setpoint]}}}
simulation: {{dt: 1e-3, duration: 0.2}}
outputs: {{diagnostics: false}}
""")
    outcome = prepare(load_scenario(path)).execute()
    result = outcome.main
    assert result.completed and np.all(np.isfinite(result.q))
    assert result.time[-1] == pytest.approx(0.2)
    assert np.max(np.abs(result.q - setpoint)) < 1e-8, name


@pytest.mark.parametrize("info", REJECTED, ids=lambda i: i.name)
def test_a_listed_arm_that_does_not_load_says_why_in_the_toolkits_words(info):
    assert info.status.startswith("rejected: ")
    reason = info.status.removeprefix("rejected: ")
    assert "\n" not in reason and "Several frames" not in reason
    assert "'link " in reason or "joint '" in reason, reason  # names the link or joint at fault
    with pytest.raises(Exception) as caught:
        load_robot(info.name)
    assert str(caught.value) == reason


def test_unknown_robot_names_only_the_arms_that_load():
    with pytest.raises(NameNotFound) as caught:
        load_robot("pandas")
    assert caught.value.choices == [*LOADABLE, "<path/to/arm.urdf>"]
    assert not set(caught.value.choices) & {i.name for i in REJECTED}


def test_so100_gripper_is_locked_by_joint_although_a_link_shares_its_name():
    robot = load_robot("so100")
    assert robot.locked_joints == ("gripper",)
    assert robot.joint_names == ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
    assert robot.model.frames[robot.frame_id("gripper")].type == pin.FrameType.BODY
    full = pin.buildModelFromUrdf(str(example_robot_data_dir() / "robots/so_arm_description/urdf/so100.urdf"))
    # Locking moves the jaw onto the gripper link: nothing is lost, so the total mass and the
    # gravity torques of the remaining joints are the full model's at the lock position.
    assert sum(i.mass for i in robot.model.inertias) == pytest.approx(sum(i.mass for i in full.inertias), rel=1e-12)
    q = np.array([0.3, -0.4, 0.5, 0.2, -0.1])
    q_full = np.append(q, robot.lock_reference[-1])
    tau_full = pin.computeGeneralizedGravity(full, full.createData(), q_full)
    tau = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q)
    np.testing.assert_allclose(tau, tau_full[:5], rtol=1e-12, atol=1e-12)
    assert robot.visual_model.ngeoms > 0  # the geometry is reduced the same way
