"""The arms known by name: example-robot-data's fixed-base arms, and where that package lives.

:mod:`adaptrack.model.robots` loads them; this module is the table (which URDF, which joints are
locked, which frame is the tool) and the lookup of example-robot-data's installed share folder
(the package ships no Python module since 6.0: the folder is found through its distribution's
files).
"""

from __future__ import annotations

import functools
import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

from adaptrack.errors import ModelError

__all__ = ["ERD_ARMS", "ErdArm", "example_robot_data_dir"]


@dataclass(frozen=True)
class ErdArm:
    """An example-robot-data arm: its URDF, the joints locked, the end-effector frame, a description."""

    urdf: str  # relative to example-robot-data's robots/ folder
    locked: tuple[str, ...] = ()
    end_effector: str = ""
    description: str = ""


#: Fixed-base arms of example-robot-data that the toolkit knows by name. Grippers are locked
#: (at their neutral opening) so that the arm proper is what is controlled.
ERD_ARMS: dict[str, ErdArm] = {
    "panda": ErdArm(
        "panda_description/urdf/panda.urdf",
        ("panda_finger_joint1", "panda_finger_joint2"),
        "panda_hand_tcp",
        "Franka Emika Panda, fingers locked",
    ),
    "ur3": ErdArm("ur_description/urdf/ur3_robot.urdf", (), "tool0", "Universal Robots UR3"),
    "ur5": ErdArm("ur_description/urdf/ur5_robot.urdf", (), "tool0", "Universal Robots UR5"),
    "ur10": ErdArm("ur_description/urdf/ur10_robot.urdf", (), "tool0", "Universal Robots UR10"),
    "xarm7": ErdArm("xarm_description/urdf/xarm7.urdf", (), "link7", "UFactory xArm7"),
    "z1": ErdArm("z1_description/urdf/z1.urdf", ("jointGripper",), "gripperStator", "Unitree Z1"),
    "so100": ErdArm("so_arm_description/urdf/so100.urdf", ("gripper",), "", "SO-ARM100, gripper locked"),
    "so101": ErdArm("so_arm_description/urdf/so101.urdf", ("gripper",), "", "SO-ARM101, gripper locked"),
    "talos_left_arm": ErdArm(
        "talos_data/robots/talos_left_arm.urdf",
        ("gripper_left_joint",),
        "",
        "PAL TALOS left arm, gripper locked",
    ),
    "double_pendulum": ErdArm("double_pendulum_description/urdf/double_pendulum.urdf", (), "", "Double pendulum"),
    "asr_twodof": ErdArm("asr_twodof_description/urdf/TwoDofs.urdf", (), "", "ASR two-DOF arm"),
    "finger_edu": ErdArm("finger_edu_description/robots/finger_edu.urdf", (), "", "TriFinger finger (edu)"),
    "kinova": ErdArm("kinova_description/robots/kinova.urdf", (), "", "Kinova Jaco2 (continuous joints)"),
}


@functools.lru_cache(maxsize=1)
def example_robot_data_dir() -> Path:
    """The installed ``share/example-robot-data`` folder (the package ships no Python module).

    Raises:
        ModelError: If example-robot-data is not installed.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelError("example-robot-data is not installed (pip install example-robot-data)") from exc
    # The RECORD's lines as text (``dist.files`` makes a path object of each of its thousands of
    # mesh entries: ~20 ms of a run's start); the first URDF under example-robot-data/ will do.
    for line in (dist.read_text("RECORD") or "").splitlines():
        entry = line.rsplit(",", 2)[0]
        parts = Path(entry).parts
        if "example-robot-data" in parts and parts[-1].endswith(".urdf"):
            located = Path(str(dist.locate_file(entry))).resolve()
            index = len(located.parts) - 1 - located.parts[::-1].index("example-robot-data")
            return Path(*located.parts[: index + 1])
    raise ModelError("example-robot-data is installed but ships no URDF files")
