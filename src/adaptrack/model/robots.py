"""Robot models: URDF loading through Pinocchio, joint locking, validation and payloads.

A :class:`Robot` bundles a Pinocchio model with its visual and collision geometry and the
metadata the rest of the toolkit needs (where it came from, which joints were locked, a
sensible end-effector frame). Robots come from three places:

* the URDFs bundled in the repository's ``robots/`` folder (``lesson_link``,
  ``two_link_planar``);
* the arms of the ``example-robot-data`` package, by name (``ur5``, ``panda``, ...);
* any fixed-base URDF path.

The toolkit handles fixed-base arms whose joints are revolute or prismatic (``nq == nv``); it
rejects floating bases, continuous (unbounded) joints, spherical and planar joints with an
:class:`~adaptrack.errors.UnsupportedJoint` naming the joint, and non-physical inertias (which
Pinocchio accepts silently) with an :class:`~adaptrack.errors.InvalidInertia` naming the link.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from adaptrack.bundled import BUNDLED_END_EFFECTOR, BUNDLED_ROBOTS, bundled_dir
from adaptrack.errors import InvalidParameter, ModelError, NameNotFound, UnsupportedJoint
from adaptrack.model.rigid_body import (
    Payload,
    check_model_inertias,
    check_rigid_body,
    check_urdf_links,
    urdf_mimic_joints,
)
from adaptrack.model.robot_catalog import ERD_ARMS, example_robot_data_dir

__all__ = [
    "Payload",
    "Robot",
    "RobotInfo",
    "available_robots",
    "bundled_robots_dir",
    "check_rigid_body",
    "example_robot_data_dir",
    "finite_joint_limits",
    "load_robot",
    "lock_joints",
]

#: Joint models whose configuration and velocity have the same size and add (q + dt v).
SUPPORTED_JOINTS = frozenset(
    {
        "JointModelRX",
        "JointModelRY",
        "JointModelRZ",
        "JointModelRevoluteUnaligned",
        "JointModelPX",
        "JointModelPY",
        "JointModelPZ",
        "JointModelPrismaticUnaligned",
    }
)


#: URDFs bundled with the repository, by name (file ``robots/<name>.urdf``); see :mod:`adaptrack.bundled`.
BUNDLED = BUNDLED_ROBOTS


def bundled_robots_dir() -> Path:
    """Folder of the bundled URDFs: ``$ADAPTRACK_ROBOTS``, else :func:`adaptrack.bundled.bundled_dir`."""
    return bundled_dir("robots")


@contextlib.contextmanager
def urdf_parser_output():
    """Capture what the C++ URDF parser writes to file descriptor 2 while the block runs.

    urdfdom prints its errors (``Error: Failed to build tree: ...`` and a source location) on
    the process's stderr, before Pinocchio raises; adaptrack reports one line instead. Yields a
    list that holds the captured text's lines once the block has run (the parser's messages of
    a successful parse are dropped).
    """
    import tempfile

    lines: list[str] = []
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all: nothing to capture
        yield lines
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read(1 << 16).decode("utf-8", "replace")
            lines.extend(line.strip() for line in text.splitlines() if line.strip())


def _parser_reason(exc: BaseException, chatter: list[str]) -> str:
    """Pinocchio's exception with the parser's own message (the first captured ``Error:`` line)."""
    errors = [line.removeprefix("Error:").strip() for line in chatter if line.startswith("Error:")]
    return f"{str(exc).rstrip('.')}: {errors[0]}" if errors else str(exc)


def _check_joints(model: pin.Model) -> None:
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        kind = joint.shortname()
        name = model.names[joint_id]
        if kind == "JointModelFreeFlyer":
            raise UnsupportedJoint(name, kind, "floating base; only fixed-base arms are supported")
        if kind in SUPPORTED_JOINTS:
            continue
        if kind.startswith("JointModelRUB"):
            reason = f"continuous joint (nq={joint.nq}, nv={joint.nv}); give it limits (type 'revolute') or lock it"
        else:
            reason = f"joint type not supported (nq={joint.nq}, nv={joint.nv}); lock it"
        raise UnsupportedJoint(name, kind, reason)


def finite_joint_limits(model: pin.Model, default_velocity: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint position and velocity limits with the missing ones filled in.

    URDFs leave limits out (continuous-like revolute joints, ``1e308`` placeholders, zero
    velocity limits); where a position limit is missing the range is [-pi, pi], where a velocity
    limit is missing it is ``default_velocity``.

    Args:
        model: The Pinocchio model.
        default_velocity: Velocity limit [rad/s] used where the URDF gives none.

    Returns:
        ``(lower, upper, velocity)``, each shape (nv,).
    """
    lower = np.asarray(model.lowerPositionLimit, float)
    upper = np.asarray(model.upperPositionLimit, float)
    finite = np.isfinite(lower) & np.isfinite(upper) & (np.abs(lower) < 1e6) & (np.abs(upper) < 1e6) & (upper > lower)
    lower = np.where(finite, lower, -np.pi)
    upper = np.where(finite, upper, np.pi)
    velocity = np.asarray(model.velocityLimit, float)
    velocity = np.where(np.isfinite(velocity) & (velocity > 0) & (velocity < 1e6), velocity, default_velocity)
    return lower, upper, velocity


# ----------------------------------------------------------------------------------------------
# Robot
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotInfo:
    """One entry of :func:`available_robots`."""

    name: str
    dof: int
    source: str
    urdf: str
    description: str = ""
    status: str = "ok"


@dataclass
class Robot:
    """A validated fixed-base arm.

    Attributes:
        name: Bundled or example-robot-data name, or the URDF file stem.
        source: ``"bundled"``, ``"example-robot-data"`` or ``"urdf"``.
        urdf_path: Absolute path of the URDF.
        model: Pinocchio model (nominal: as described by the URDF, locked joints removed).
        locked_joints: Joints removed from the model, held at their reference position.
        end_effector: A frame at the tool, for drawing paths and attaching payloads.
        package_dirs: Folders used to resolve ``package://`` URIs.
        lock_reference: Configuration of the full (unlocked) model at which the locked joints
            are held; ``None`` when nothing is locked.

    The geometry (:attr:`visual_model`, :attr:`collision_model`) is read on first use: the
    dynamics never need it, and loading an arm's meshes costs more than a short simulation.
    """

    name: str
    source: str
    urdf_path: Path
    model: pin.Model
    locked_joints: tuple[str, ...] = ()
    end_effector: str = ""
    package_dirs: tuple[str, ...] = ()
    lock_reference: np.ndarray | None = None
    body_names: tuple[str, ...] = field(default=(), init=False)
    _geometry: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.body_names = tuple(_body_name(self.model, j) for j in range(1, self.model.njoints))
        if not self.end_effector:
            self.end_effector = self.body_names[-1]

    def __getstate__(self) -> dict:
        """Pickled without its loaded geometry (hundreds of MB of meshes): reloaded on first use."""
        state = self.__dict__.copy()
        state["_geometry"] = None
        return state

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry, ``package://`` meshes resolved (loaded on first use)."""
        return self._geometries()[0]

    @property
    def collision_model(self) -> pin.GeometryModel:
        """Collision geometry (loaded on first use)."""
        return self._geometries()[1]

    def _geometries(self) -> tuple[pin.GeometryModel, pin.GeometryModel]:
        if self._geometry is None:
            dirs = list(self.package_dirs)
            try:
                with urdf_parser_output() as chatter:
                    full, collision, visual = pin.buildModelsFromUrdf(str(self.urdf_path), package_dirs=dirs)
                if self.locked_joints:
                    assert self.lock_reference is not None  # set with the locked joints
                    ids = [full.getJointId(j) for j in self.locked_joints]
                    _, (visual, collision) = lock_joints(full, ids, self.lock_reference, [visual, collision])
            except (RuntimeError, ValueError) as exc:
                raise ModelError(
                    f"{self.urdf_path}: Pinocchio could not load its geometry ({_parser_reason(exc, chatter)})"
                ) from exc
            self._geometry = (visual, collision)
        return self._geometry

    @property
    def nv(self) -> int:
        """Number of degrees of freedom."""
        return int(self.model.nv)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the actuated joints, in velocity order."""
        return tuple(self.model.names[j] for j in range(1, self.model.njoints))

    @property
    def frame_names(self) -> tuple[str, ...]:
        """Names of all frames of the model."""
        return tuple(f.name for f in self.model.frames)

    def joint_id(self, name: str) -> int:
        """Pinocchio joint index (1-based) of ``name``; lists the joints when unknown."""
        if name in self.joint_names:
            return int(self.model.getJointId(name))
        raise NameNotFound("joint", name, self.joint_names)

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name``; lists the frames when unknown.

        When a link and a joint share a name (z1's ``gripperStator``), the link's frame wins.
        """
        matches = [i for i, frame in enumerate(self.model.frames) if frame.name == name]
        if not matches:
            raise NameNotFound("frame", name, self.frame_names)
        for i in matches:
            if self.model.frames[i].type == pin.FrameType.BODY:
                return i
        return matches[0]

    def payload_joint(self, payload: Payload) -> int:
        """Index (1-based) of the joint whose body carries ``payload``."""
        return int(self.model.frames[self.frame_id(payload.frame)].parentJoint)

    def payload_inertia_in_joint(self, payload: Payload) -> pin.Inertia:
        """The payload's spatial inertia expressed in its carrying joint's frame."""
        frame = self.model.frames[self.frame_id(payload.frame)]
        return frame.placement.act(payload.spatial_inertia())

    def with_payloads(self, payloads: Iterable[Payload]) -> pin.Model:
        """A copy of the model with ``payloads`` rigidly added; the nominal model is untouched.

        Returns:
            A new Pinocchio model whose joint inertias include the payloads.
        """
        model = self.model.copy()
        for payload in payloads:
            joint = self.payload_joint(payload)
            model.inertias[joint] = model.inertias[joint] + self.payload_inertia_in_joint(payload)
        return model

    def set_gravity(self, gravity) -> None:
        """Set the gravity vector [m/s^2] of :attr:`model` (base frame), shape (3,).

        Models derived afterwards (payload copies, the plant, every controller's model) carry it,
        and so do the regressors, which read ``model.gravity``.

        Raises:
            InvalidParameter: Not three finite numbers.
        """
        vector = np.asarray(gravity, dtype=float)
        if vector.shape != (3,) or not np.all(np.isfinite(vector)):
            raise InvalidParameter(f"gravity: expected 3 finite values [m/s^2], got {gravity}")
        self.model.gravity = pin.Motion(vector, np.zeros(3))

    @property
    def gravity(self) -> np.ndarray:
        """The model's gravity vector [m/s^2], shape (3,)."""
        return np.array(self.model.gravity.linear, dtype=float)

    def neutral(self) -> np.ndarray:
        """Neutral configuration (zeros for revolute and prismatic joints), shape (nv,)."""
        return pin.neutral(self.model)

    def info(self) -> RobotInfo:
        """Summary of this robot."""
        return RobotInfo(self.name, self.nv, self.source, str(self.urdf_path))


def _body_name(model: pin.Model, joint_id: int) -> str:
    """Name of the link moved by ``joint_id``: its first body frame."""
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY and frame.parentJoint == joint_id:
            return frame.name
    return model.names[joint_id]


def _resolve(name_or_path: str | os.PathLike, base_dir: Path | None) -> tuple[str, str, Path, tuple[str, ...], str]:
    text = str(name_or_path)
    if text in BUNDLED:
        path = bundled_robots_dir() / f"{text}.urdf"
        return text, "bundled", path, (), BUNDLED_END_EFFECTOR.get(text, "")
    if text in ERD_ARMS:
        arm = ERD_ARMS[text]
        return text, "example-robot-data", example_robot_data_dir() / "robots" / arm.urdf, arm.locked, arm.end_effector
    if text.endswith(".urdf") or os.sep in text or "/" in text:
        path = Path(text).expanduser()
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        return path.stem, "urdf", path.resolve(), (), ""
    loadable = [info.name for info in available_robots() if info.status == "ok"]
    raise NameNotFound("robot", text, [*loadable, "<path/to/arm.urdf>"])


def load_robot(
    name_or_path: str | os.PathLike,
    locked_joints: Sequence[str] | None = None,
    *,
    lock_positions: dict[str, float] | None = None,
    base_dir: str | os.PathLike | None = None,
    end_effector: str | None = None,
) -> Robot:
    """Load and validate a fixed-base arm.

    Args:
        name_or_path: A bundled name (``"lesson_link"``), an example-robot-data arm
            (``"panda"``), or a path to a URDF file.
        locked_joints: Joints to remove from the model; ``None`` keeps the default for named
            arms (grippers locked) and locks nothing for a URDF path. These are in addition to
            nothing: passing a list replaces the default.
        lock_positions: Position of each locked joint in [rad] or [m] (default: neutral).
        base_dir: Folder that a relative URDF path is resolved against.
        end_effector: Frame used as the tool (default: the arm's known tool frame, else the
            last link).

    Returns:
        The validated :class:`Robot`.

    Raises:
        NameNotFound: Unknown robot name, locked joint or end-effector frame.
        UnsupportedJoint: Floating base or a joint type that is not revolute or prismatic.
        InvalidInertia: A link with a non-physical inertia.
        ModelError: A missing or unparsable URDF, or a mimic joint that is not locked.
    """
    name, source, urdf_path, default_locked, default_ee = _resolve(
        name_or_path, Path(base_dir) if base_dir is not None else None
    )
    if not urdf_path.is_file():
        raise ModelError(f"URDF file not found: {urdf_path}")
    package_dirs = _package_dirs(urdf_path)
    check_urdf_links(urdf_path)
    try:
        with urdf_parser_output() as chatter:
            model = pin.buildModelFromUrdf(str(urdf_path))  # kinematics and inertias; meshes on demand
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"{urdf_path}: Pinocchio could not parse it ({_parser_reason(exc, chatter)})") from exc
    locked = tuple(default_locked if locked_joints is None else locked_joints)
    reference = None
    if locked:
        all_joints = [model.names[j] for j in range(1, model.njoints)]
        reference = pin.neutral(model)
        ids = []
        for joint in locked:
            if joint not in all_joints:
                raise NameNotFound("joint", joint, all_joints)
            joint_id = model.getJointId(joint)
            ids.append(joint_id)
            if lock_positions and joint in lock_positions:
                reference[model.joints[joint_id].idx_q] = float(lock_positions[joint])
        try:
            model = lock_joints(model, ids, reference)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"{urdf_path}: cannot lock {list(locked)} ({exc})") from exc
    if lock_positions:
        unknown = set(lock_positions) - set(locked)
        if unknown:
            raise NameNotFound("locked joint", sorted(unknown)[0], locked)
    for joint, leader in urdf_mimic_joints(urdf_path).items():
        if joint not in locked:
            raise ModelError(
                f"{urdf_path}: joint '{joint}' mimics '{leader}' (<mimic> tag): mimic couplings are not supported; "
                f"lock it (robot.locked_joints) or remove the tag"
            )
    if model.nv == 0:
        raise ModelError(f"{urdf_path}: the model has no moving joint")
    _check_joints(model)
    robot = Robot(
        name=name,
        source=source,
        urdf_path=urdf_path,
        model=model,
        locked_joints=locked,
        end_effector=end_effector or default_ee,
        package_dirs=package_dirs,
        lock_reference=reference,
    )
    robot.frame_id(robot.end_effector)  # raises, listing the frames, when unknown
    check_model_inertias(model, robot.body_names)
    return robot


def lock_joints(model: pin.Model, joint_ids: Sequence[int], reference: np.ndarray, geometries=None):
    """``pin.buildReducedModel`` by joint index, safe when a joint shares its name with a link.

    Pinocchio looks each locked joint's frame up by name, and fails ("several frames match")
    when a link has the same name (so100's joint and link ``gripper``). The locked joints are
    given unique names for the reduction and their original names back afterwards; a link
    and a fixed-joint frame may then share a name, which :meth:`Robot.frame_id` resolves to the
    link.

    Args:
        model: The full model (left unchanged).
        joint_ids: Indices of the joints to lock.
        reference: Configuration of the full model at which they are held, shape (nq,).
        geometries: Optional list of geometry models to reduce along with it.

    Returns:
        The reduced model, or ``(model, [geometry, ...])`` when ``geometries`` is given.
    """
    model = model.copy()
    original = {}
    for joint_id in joint_ids:
        name = model.names[joint_id]
        unique = f"{name}#locked{joint_id}"
        original[unique] = name
        model.names[joint_id] = unique
        for i, frame in enumerate(model.frames):
            if frame.type == pin.FrameType.JOINT and frame.parentJoint == joint_id and frame.name == name:
                model.frames[i].name = unique
    if geometries is None:
        reduced = pin.buildReducedModel(model, list(joint_ids), reference)
    else:
        reduced, geometries = pin.buildReducedModel(model, list(geometries), list(joint_ids), reference)
    for i, frame in enumerate(reduced.frames):
        if frame.name in original:
            reduced.frames[i].name = original[frame.name]
    return reduced if geometries is None else (reduced, geometries)


def _package_dirs(urdf_path: Path) -> tuple[str, ...]:
    """Folders that resolve ``package://NAME/...``: example-robot-data's share and the URDF's parents."""
    dirs = []
    try:
        dirs.append(str(example_robot_data_dir().parent))
    except ModelError:
        pass
    dirs.extend(str(p) for p in list(urdf_path.parents)[:4])
    return tuple(dirs)


@functools.lru_cache(maxsize=1)
def available_robots() -> tuple[RobotInfo, ...]:
    """Every robot the toolkit can load by name, with DOF and source.

    Arms of example-robot-data that fail validation are listed with ``status`` giving the
    reason, so a user sees why a known arm is not offered; those have ``dof == 0``.
    """
    entries = []
    for name, description in BUNDLED.items():
        entries.append(_info(name, description))
    for name, arm in ERD_ARMS.items():
        entries.append(_info(name, arm.description))
    return tuple(entries)


def _info(name: str, description: str) -> RobotInfo:
    try:
        robot = load_robot(name)
    except (ModelError, NameNotFound) as exc:
        source = "bundled" if name in BUNDLED else "example-robot-data"
        return RobotInfo(name, 0, source, "", description, f"rejected: {exc}")
    return RobotInfo(name, robot.nv, robot.source, str(robot.urdf_path), description)
