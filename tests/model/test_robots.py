"""Robot loading, validation (rejections with clear messages) and payloads."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from adaptrack.errors import InvalidInertia, InvalidParameter, NameNotFound, UnsupportedJoint
from adaptrack.model.parameters import Parameterization, ParameterSpace
from adaptrack.model.regressor import Dynamics
from adaptrack.model.robots import Payload, bundled_robots_dir, check_rigid_body, load_robot
from adaptrack.sim.simulation import Plant, ScheduledPayload

BUNDLED_URDFS = sorted(bundled_robots_dir().glob("*.urdf"))


def one_link_urdf(joint_type="revolute", mass="1.0", inertia=(0.01, 0.01, 0.01), limit=True):
    limit_tag = '<limit lower="-1" upper="1" effort="10" velocity="1"/>' if limit else ""
    ixx, iyy, izz = inertia
    return f"""<?xml version="1.0"?>
<robot name="probe">
  <link name="base"/>
  <joint name="j1" type="{joint_type}">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/>{limit_tag}
  </joint>
  <link name="l1">
    <inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>
  </link>
</robot>
"""


# -- loading ------------------------------------------------------------------------------------


def test_there_are_bundled_urdfs():
    names = {p.stem for p in BUNDLED_URDFS}
    assert {"lesson_link", "two_link_planar"} <= names


@pytest.mark.parametrize("path", BUNDLED_URDFS, ids=lambda p: p.stem)
def test_every_bundled_urdf_loads(path: Path):
    by_name = load_robot(path.stem)
    by_path = load_robot(str(path))
    assert by_name.source == "bundled" and by_path.source == "urdf"
    assert by_name.nv == by_path.nv >= 1
    assert by_name.model.nq == by_name.model.nv
    theta_a = ParameterSpace.for_robot(by_name).theta_of(by_name.model)
    theta_b = ParameterSpace.for_robot(by_path).theta_of(by_path.model)
    assert np.isfinite(theta_a).all()
    assert np.array_equal(theta_a, theta_b)
    assert by_name.model.existFrame(by_name.end_effector)


def test_lesson_link_physical_values(get_robot):
    robot = get_robot("lesson_link")
    inertia = robot.model.inertias[1]
    # J about the joint axis (y) = I_yy,com + m (c_x^2 + c_z^2); h = m g l.
    c = inertia.lever
    j_axis = inertia.inertia[1, 1] + inertia.mass * (c[0] ** 2 + c[2] ** 2)
    g = np.linalg.norm(robot.model.gravity.linear)
    assert abs(j_axis - 2.5) < 1e-12
    assert abs(inertia.mass * g * abs(c[2]) - 5.0) < 1e-12
    assert np.array_equal(robot.model.damping, [0.8])


def test_two_link_planar_damping_and_names(get_robot):
    robot = get_robot("two_link_planar")
    assert robot.joint_names == ("shoulder", "elbow")
    assert robot.body_names == ("upper_arm", "forearm")
    assert np.allclose(robot.model.damping, [0.15, 0.08], rtol=0, atol=0)


def test_panda_fingers_locked(get_robot):
    robot = get_robot("panda")
    assert robot.nv == 7
    assert set(robot.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert "panda_finger_joint1" not in robot.joint_names
    assert robot.model.existFrame("panda_hand_tcp")


# -- rejections -------------------------------------------------------------------------------


def test_rejects_floating_base(write_urdf):
    path = write_urdf("floating", one_link_urdf("floating", limit=False))
    with pytest.raises(UnsupportedJoint, match=r"joint 'j1' \(JointModelFreeFlyer\): floating base") as info:
        load_robot(str(path))
    assert info.value.joint == "j1"


def test_rejects_continuous_joint(write_urdf):
    path = write_urdf("continuous", one_link_urdf("continuous", limit=False))
    # The model really has nq != nv: that is what makes it unsupported.
    model = pin.buildModelFromUrdf(str(path))
    assert (model.nq, model.nv) == (2, 1)
    with pytest.raises(UnsupportedJoint, match=r"joint 'j1'.*continuous joint \(nq=2, nv=1\)"):
        load_robot(str(path))


@pytest.mark.parametrize("mass", ["0.0", "-1.5"])
def test_rejects_non_positive_mass(write_urdf, mass):
    path = write_urdf("mass", one_link_urdf(mass=mass))
    pin.buildModelFromUrdf(str(path))  # Pinocchio itself accepts it silently
    with pytest.raises(InvalidInertia, match=r"non-physical inertia of 'link l1': mass must be > 0 kg") as info:
        load_robot(str(path))
    assert info.value.body == "link l1"


def test_rejects_inertia_not_positive_definite(write_urdf):
    path = write_urdf("notpd", one_link_urdf(inertia=(0.01, -0.01, 0.01)))
    with pytest.raises(InvalidInertia, match=r"'link l1': inertia about the CoM is not positive definite"):
        load_robot(str(path))


def test_rejects_triangle_inequality_in_urdf(write_urdf):
    path = write_urdf("triangle", one_link_urdf(inertia=(0.01, 0.01, 0.05)))
    pin.buildModelFromUrdf(str(path))  # accepted by Pinocchio
    with pytest.raises(InvalidInertia, match=r"'link l1': principal moments .* violate the triangle inequality"):
        load_robot(str(path))


def test_accepts_a_valid_one_link(write_urdf):
    robot = load_robot(str(write_urdf("fine", one_link_urdf())))
    assert robot.nv == 1 and robot.joint_names == ("j1",)


def test_payload_rejects_triangle_inequality():
    with pytest.raises(InvalidInertia, match=r"'box': principal moments .* violate the triangle inequality"):
        Payload("tool", 1.0, inertia=(0.01, 0.01, 0.05), name="box")
    with pytest.raises(InvalidInertia, match=r"mass must be > 0"):
        Payload("tool", -1.0, inertia=(0.01, 0.01, 0.01))
    with pytest.raises(InvalidInertia, match=r"not positive definite"):
        Payload("tool", 1.0, inertia=(0.0, 0.0, 0.0))


def test_check_rigid_body_boundaries():
    # A thin rod (I_xx ~ 0 within rounding) at exact equality I_yy + I_xx = I_zz passes.
    check_rigid_body("slab", 1.0, np.diag([1e-3, 1.0, 1.001]))
    with pytest.raises(InvalidInertia, match="triangle"):
        check_rigid_body("bad", 1.0, np.diag([1e-3, 1.0, 1.01]))
    with pytest.raises(InvalidInertia, match="not symmetric"):
        check_rigid_body("skew", 1.0, np.array([[1.0, 0.1, 0], [0, 1.0, 0], [0, 0, 1.0]]))


def test_rejects_unknown_locked_joint_listing_valid_ones():
    with pytest.raises(NameNotFound, match=r"unknown joint 'wrist'; valid: shoulder, elbow") as info:
        load_robot("two_link_planar", locked_joints=["wrist"])
    assert info.value.choices == ["shoulder", "elbow"]


def test_rejects_unknown_frame_for_payload_listing_frames(get_robot):
    robot = get_robot("two_link_planar")
    payload = Payload("gripper", 1.0, inertia=(0.01, 0.01, 0.01))
    pattern = r"unknown frame 'gripper'; valid: .*\bforearm\b.*\btool\b"
    with pytest.raises(NameNotFound, match=pattern):
        robot.with_payloads([payload])
    with pytest.raises(NameNotFound, match=pattern):
        Plant(robot, [ScheduledPayload(payload, 0.0)])


def test_rejects_unknown_robot_name():
    with pytest.raises(
        NameNotFound,
        match=r"unknown robot 'pandaa'; valid: lesson_link, two_link_planar, "
        r"slotine_li_two_link, panda",
    ):
        load_robot("pandaa")


def test_rejects_unknown_parameter_in_subset(get_robot):
    robot = get_robot("two_link_planar")
    space = ParameterSpace.for_robot(robot)
    theta = space.theta_of(robot.model)
    with pytest.raises(NameNotFound, match=r"unknown parameter 'forearm.mass'; valid: upper_arm.m, upper_arm.mc_x"):
        Parameterization.subset(space, ["forearm.m", "forearm.mass"], theta)
    with pytest.raises(InvalidParameter, match="repeated"):
        Parameterization.subset(space, ["forearm.m", "forearm.m"], theta)


def test_missing_urdf_file(tmp_path):
    from adaptrack.errors import ModelError

    with pytest.raises(ModelError, match="URDF file not found"):
        load_robot(str(tmp_path / "nothing.urdf"))


# -- payloads ----------------------------------------------------------------------------------


def test_payload_adds_exactly_its_inertia_and_leaves_nominal_untouched():
    robot = load_robot("two_link_planar")  # a private copy: the test checks it is not mutated
    nominal_before = [pin.Inertia(i) for i in robot.model.inertias]
    theta_before = ParameterSpace.for_robot(robot).theta_of(robot.model)
    # 1 kg box, its CoM 2 cm above the tool frame, which sits 0.35 m along the forearm's x.
    payload = Payload.box("tool", 1.0, (0.04, 0.04, 0.04), com=(0.0, 0.0, 0.02))
    model = robot.with_payloads([payload])

    theta_before_again = ParameterSpace.for_robot(robot).theta_of(robot.model)
    assert np.array_equal(theta_before, theta_before_again)
    for before, now in zip(nominal_before, robot.model.inertias):
        assert before == now

    forearm = robot.joint_id("elbow")
    added = model.inertias[forearm].toDynamicParameters() - robot.model.inertias[forearm].toDynamicParameters()
    # Independent: point of mass at r = (0.35, 0, 0.02) in the forearm frame, box inertia about its CoM.
    m, r = 1.0, np.array([0.35, 0.0, 0.02])
    i_com = m * 0.04**2 / 6.0  # cube of edge a: m a^2 / 6 about every axis
    i_origin = i_com * np.eye(3) + m * (r @ r * np.eye(3) - np.outer(r, r))
    expected = np.array(
        [m, *(m * r), i_origin[0, 0], i_origin[0, 1], i_origin[1, 1], i_origin[0, 2], i_origin[1, 2], i_origin[2, 2]]
    )
    assert np.allclose(added, expected, rtol=0, atol=1e-14)
    assert abs(model.inertias[forearm].mass - robot.model.inertias[forearm].mass - 1.0) < 1e-14
    # The other body is unchanged.
    assert model.inertias[1] == robot.model.inertias[1]

    # Gravity torque of the extra mass at q = 0 (links horizontal): m g x about each joint.
    q = np.zeros(2)
    delta_g = Dynamics(model).gravity(q) - Dynamics(robot.model).gravity(q)
    assert np.allclose(np.abs(delta_g), 9.81 * m * np.array([0.45 + 0.35, 0.35]), rtol=0, atol=1e-12)


def test_payload_on_panda_hand_lands_on_link7(get_robot):
    robot = get_robot("panda")
    payload = Payload.box("panda_hand_tcp", 2.0, (0.08, 0.08, 0.08))
    joint = robot.payload_joint(payload)
    assert robot.joint_names[joint - 1] == "panda_joint7"
    model = robot.with_payloads([payload])
    masses = np.array([i.mass for i in model.inertias[1:]]) - np.array([i.mass for i in robot.model.inertias[1:]])
    assert np.allclose(masses, np.eye(7)[6] * 2.0, rtol=0, atol=1e-12)


def test_payload_constructors_inertia():
    sphere = Payload.sphere("tool", 2.0, 0.1)
    assert np.allclose(sphere.inertia_matrix, np.eye(3) * 0.4 * 2.0 * 0.01, rtol=0, atol=1e-15)
    cyl = Payload.cylinder("tool", 3.0, 0.05, 0.2)
    expected = np.diag([3.0 * (3 * 0.05**2 + 0.2**2) / 12] * 2 + [0.5 * 3.0 * 0.05**2])
    assert np.allclose(cyl.inertia_matrix, expected, rtol=0, atol=1e-15)
    with pytest.raises(InvalidInertia, match="size must be 3 positive"):
        Payload.box("tool", 1.0, (0.1, -0.1, 0.1))


def test_lock_joint_reduces_model():
    robot = load_robot("two_link_planar", locked_joints=["elbow"], lock_positions={"elbow": 0.5})
    assert robot.nv == 1 and robot.joint_names == ("shoulder",)
    # The locked forearm's mass is merged into the upper arm.
    assert abs(robot.model.inertias[1].mass - (3.2 + 1.6)) < 1e-12
    with pytest.raises(NameNotFound, match=re.escape("unknown locked joint 'shoulder'")):
        load_robot("two_link_planar", locked_joints=["elbow"], lock_positions={"shoulder": 0.1})
