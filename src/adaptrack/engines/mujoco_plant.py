r"""An independent plant: the arm simulated by MuJoCo, built from the same URDF as the controller.

Every other plant of adaptrack is Pinocchio's model of the URDF integrated by adaptrack's own
RK4. This one is MuJoCo's: MuJoCo compiles the URDF itself (its own parser, its own inertia
handling, its own forward dynamics and integrator), so a controller validated on it has met a
second opinion on the physics, as engineers in the field do before hardware.

How the model is built (:func:`mujoco_urdf`, :class:`MujocoPlant`):

* **The URDF, as MuJoCo reads it.** Visual and collision geometry, ``<transmission>`` and
  ``<gazebo>`` blocks are removed (the dynamics need no meshes) and a
  ``<mujoco><compiler .../></mujoco>`` element is added: ``balanceinertia="false"`` (the URDF's
  inertias are used as written, never "fixed"), ``inertiafromgeom="false"`` (a link without
  ``<inertial>`` is massless, as in Pinocchio, not given a mass from its meshes),
  ``fusestatic="false"`` (links behind fixed joints stay bodies, so payload frames exist).
  MuJoCo diagonalizes each full URDF inertia into principal axes, an exact change of frame.
* **Locked joints** (the Panda's fingers) become ``type="fixed"`` joints, their lock position
  folded into the joint's ``<origin>`` — the same rigid body Pinocchio's reduced model merges.
* **Payloads** are bodies of their own, children of the body of their frame at the frame's
  placement, without a joint: welded rigidly. Attach and detach **rebuild** the model — one
  compiled ``MjModel`` per payload phase, made up front; at an event the plant's state (``qpos``,
  ``qvel``, time, the warm start) is copied into the next phase's ``MjData``. A rebuilt model is
  exact, where a weld *equality constraint* is soft (Baumgarte-stabilized) and would let the
  payload move a little on its frame.
* **Joint terms.** ``damping`` (default: the URDF's ``<dynamics damping>``, which MuJoCo's
  parser reads — the same viscous term as the Pinocchio plant), ``armature`` (default zero, as
  Pinocchio's) and ``frictionloss`` (MuJoCo's dry friction, a constraint; default zero) per
  joint.
* **Actuators.** One ``motor`` per joint (gear 1, torque in N m); with ``ctrlrange=True``, a
  ``ctrlrange`` from the URDF effort limits so MuJoCo clips the torque as real drives do (an
  effort limit that is missing, 0 or infinite, leaves that motor unlimited). Off by default, like
  the Pinocchio plant's saturation: ``ctrlrange=None`` follows the run's ``saturation``
  (``plant.saturation`` of a scenario), and a run that clips says how often (summary.json
  ``clipping``, per joint).
* **Off by default**: contacts (``mjDSBL_CONTACT``; the geometry is gone anyway) and the joint
  range limits (``mjDSBL_LIMIT``; the Pinocchio plant has neither). Gravity is MuJoCo's default,
  :math:`(0, 0, -9.81)` m/s², the same as Pinocchio's.
* **Integrator and step**: MuJoCo's own, ``implicitfast`` (default), ``rk4`` or ``euler``,
  ``timestep`` in seconds. ``implicitfast`` treats the joint damping implicitly (stable for stiff
  damping), so its trajectory differs from an explicit one at order ``timestep``.

With zero frictionloss and no limit or contact constraints, MuJoCo's ``mj_forward`` gives
:math:`\ddot q = M^{-1}(\tau - B\dot q - c(q,\dot q))` — the same physics as Pinocchio's ABA on
the same URDF, to rounding (``tests/engines/test_mujoco_plant.py`` checks it on logged runs).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import ClassVar, cast

import numpy as np

from adaptrack.errors import InvalidParameter, ModelError
from adaptrack.model.robots import Robot

__all__ = ["INTEGRATORS", "MujocoPlant", "MujocoSettings", "mujoco_plant_for", "mujoco_urdf"]

#: MuJoCo integrators a scenario may name, by their MuJoCo names.
INTEGRATORS = ("implicitfast", "rk4", "euler")


@dataclass(frozen=True)
class MujocoSettings:
    """How the MuJoCo plant is built and integrated (module notes).

    Attributes:
        integrator: ``"implicitfast"``, ``"rk4"`` or ``"euler"``.
        timestep: MuJoCo's step [s].
        armature: Joint armature [kg m^2] per joint, shape (nv,), or ``None`` (zero).
        damping: Joint viscous damping [N m s/rad] per joint, or ``None`` (the URDF's).
        frictionloss: MuJoCo's dry joint friction [N m] per joint, or ``None`` (zero).
        ctrlrange: Clip each motor at the URDF effort limit (``None``, default: as the
            simulation's ``saturation``, off unless asked for; a plant built alone: off).
        contacts: Keep MuJoCo's contact solver on (there is no geometry to collide unless a
            caller adds some; off by default).
    """

    #: The engine that steps this plant, and how messages name it (:mod:`adaptrack.engines.plants`).
    engine: ClassVar[str] = "mujoco"
    label: ClassVar[str] = "MuJoCo's"

    integrator: str = "implicitfast"
    timestep: float = 1e-3
    armature: tuple[float, ...] | None = None
    damping: tuple[float, ...] | None = None
    frictionloss: tuple[float, ...] | None = None
    ctrlrange: bool | None = None
    contacts: bool = False

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise InvalidParameter(f"integrator must be one of {', '.join(INTEGRATORS)}, got {self.integrator!r}")
        if not (isinstance(self.timestep, (int, float)) and math.isfinite(self.timestep) and self.timestep > 0):
            raise InvalidParameter(f"timestep must be a positive number of seconds, got {self.timestep!r}")
        for label in ("armature", "damping", "frictionloss"):
            value = getattr(self, label)
            if value is None:
                continue
            array = np.atleast_1d(np.asarray(value, dtype=float))
            if not (np.all(np.isfinite(array)) and np.all(array >= 0)):
                raise InvalidParameter(f"{label}: values must be finite and >= 0, got {list(array)}")
            object.__setattr__(self, label, tuple(float(v) for v in array))

    def bind(self, sim) -> tuple[MujocoSettings, MujocoPlant]:
        """These settings checked against ``sim`` (a :class:`~adaptrack.sim.simulation.Simulation`), and the plant."""
        return mujoco_plant_for(sim, self, sim.plant.coulomb)

    def summary(self, sim) -> dict:
        """The ``engine`` block of ``summary.json`` for a run on this plant."""
        import importlib.metadata

        try:
            version = importlib.metadata.version("mujoco")
        except importlib.metadata.PackageNotFoundError:
            version = "not installed"
        return {
            "plant": "mujoco",
            "mujoco": version,
            **self.as_dict(),
            "control": "sampled",
            "control_rate": sim.control_rate,
            "log_step": sim.dt,
            "payloads": "one model per payload phase, payload bodies welded to their frames",
        }

    def as_dict(self) -> dict:
        """The settings as plain JSON values (for ``summary.json``)."""
        return {
            "integrator": self.integrator,
            "timestep": self.timestep,
            "armature": None if self.armature is None else list(self.armature),
            "damping": None if self.damping is None else list(self.damping),
            "frictionloss": None if self.frictionloss is None else list(self.frictionloss),
            "ctrlrange": self.ctrlrange,
            "contacts": self.contacts,
        }


def _joint_values(label: str, values: tuple[float, ...] | None, robot: Robot) -> np.ndarray | None:
    if values is None:
        return None
    array = np.asarray(values, dtype=float)
    if array.size == 1:
        array = np.full(robot.nv, float(array[0]))
    if array.shape != (robot.nv,):
        raise InvalidParameter(
            f"{label}: expected {robot.nv} values (joints {', '.join(robot.joint_names)}), got {len(values)}"
        )
    return array


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    r, p, y = rpy
    return (
        _rotation(np.array([0.0, 0.0, 1.0]), y)
        @ _rotation(np.array([0.0, 1.0, 0.0]), p)
        @ _rotation(np.array([1.0, 0.0, 0.0]), r)
    )


def _matrix_rpy(R: np.ndarray) -> tuple[float, float, float]:
    # URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) > 1e-12:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _numbers(text: str | None, count: int, default: float) -> list[float]:
    if text is None:
        return [default] * count
    return [float(v) for v in text.split()]


def _lock(joint: ET.Element, value: float) -> None:
    """Turn ``joint`` into a fixed joint held at ``value`` (its motion folded into ``<origin>``)."""
    kind = joint.get("type")
    joint.set("type", "fixed")
    for tag in ("limit", "dynamics", "mimic", "calibration", "safety_controller"):
        for child in joint.findall(tag):
            joint.remove(child)
    if value == 0.0:
        return
    axis_el = joint.find("axis")
    axis = np.array(
        _numbers(None if axis_el is None else axis_el.get("xyz"), 3, 0.0) if axis_el is not None else [1.0, 0.0, 0.0]
    )  # URDF's default axis
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz = np.array(_numbers(origin.get("xyz"), 3, 0.0))
    R = _rpy_matrix(_numbers(origin.get("rpy"), 3, 0.0))
    if kind in ("revolute", "continuous"):
        R = R @ _rotation(axis, value)
    elif kind == "prismatic":
        xyz = xyz + R @ (axis / np.linalg.norm(axis) * value)
    origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
    origin.set("rpy", " ".join(repr(float(v)) for v in _matrix_rpy(R)))


def mujoco_urdf(robot: Robot) -> str:
    """The robot's URDF as handed to MuJoCo's compiler (module notes): text.

    Raises:
        ModelError: If the URDF cannot be read.
    """
    try:
        root = ET.parse(robot.urdf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelError(f"{robot.urdf_path}: cannot read it for MuJoCo ({exc})") from exc
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for tag in ("transmission", "gazebo", "mujoco"):
        for element in root.findall(tag):
            root.remove(element)
    reference = robot.lock_reference
    full_names = {}
    if robot.locked_joints:
        import pinocchio as pin

        full = pin.buildModelFromUrdf(str(robot.urdf_path))
        assert reference is not None  # set with the locked joints (Robot.lock)
        full_names = {name: float(reference[full.joints[full.getJointId(name)].idx_q]) for name in robot.locked_joints}
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name in full_names:
            _lock(joint, full_names[name])
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(
        extension,
        "compiler",
        {
            "discardvisual": "true",
            "balanceinertia": "false",
            "fusestatic": "false",
            "inertiafromgeom": "false",
            "strippath": "true",
        },
    )
    return ET.tostring(root, encoding="unicode")


def _child_links(urdf_text: str) -> dict[str, str]:
    root = ET.fromstring(urdf_text)
    out: dict[str, str] = {}
    for joint in root.iter("joint"):
        child = joint.find("child")
        name = joint.get("name")
        if child is not None and name:
            out[name] = cast(str, child.get("link"))  # <child link=...> is required (the URDF parsed)
    return out


class MujocoPlant:
    r"""The true arm in MuJoCo: the robot's URDF, its payload schedule and the settings.

    Args:
        robot: The nominal robot (its URDF, locked joints and effort limits are used).
        payloads: Scheduled payloads (:class:`~adaptrack.sim.simulation.ScheduledPayload`).
        settings: :class:`MujocoSettings`.
        event_times: Instants [s] at which the set of attached payloads changes, the phase
            boundaries (default: the payloads' ``t_on``/``t_off`` as given); a caller that logs
            on a grid passes the events snapped onto it.

    Attributes:
        phase_times: Start time [s] of each payload phase, starting at 0.
        models: One compiled ``mujoco.MjModel`` per phase.
        attached: Indices of the payloads attached in each phase.
        torque_limits: The motors' ``ctrlrange`` bound [N m] per joint (``inf``: unlimited).
    """

    engine: ClassVar[str] = "mujoco"
    label: ClassVar[str] = "MuJoCo's"

    def __init__(
        self,
        robot: Robot,
        payloads=(),
        settings: MujocoSettings | None = None,
        event_times: Sequence[float] | None = None,
    ):
        import mujoco

        self._mj = mujoco
        self.robot = robot
        self.payloads = tuple(payloads)
        self.settings = settings = MujocoSettings() if settings is None else settings
        self._armature = _joint_values("armature", settings.armature, robot)
        self._damping = _joint_values("damping", settings.damping, robot)
        self._frictionloss = _joint_values("frictionloss", settings.frictionloss, robot)
        limits = np.asarray(robot.model.effortLimit, dtype=float)
        usable = np.isfinite(limits) & (limits > 0) & (limits < 1e30)
        self.torque_limits = np.where(usable & bool(settings.ctrlrange), limits, np.inf)
        self.urdf = mujoco_urdf(robot)
        self._child_link = _child_links(self.urdf)
        if event_times is None:
            events = {0.0}
            for item in self.payloads:
                events.update(t for t in (item.t_on, item.t_off) if math.isfinite(t))
            event_times = sorted(events)
        self.phase_times = sorted({0.0, *(float(t) for t in event_times)})
        self.attached: list[tuple[int, ...]] = []
        self.models = []
        for start in self.phase_times:
            active = tuple(i for i, item in enumerate(self.payloads) if item.attached(start + 1e-12))
            self.attached.append(active)
            self.models.append(self._compile(active))
        first = self.models[0]
        names = [first.joint(j).name for j in range(first.njnt)]
        missing = [j for j in robot.joint_names if j not in names]
        if missing or first.nv != robot.nv:
            raise ModelError(
                f"{robot.urdf_path}: MuJoCo's model has joints {names}, adaptrack's {list(robot.joint_names)}"
            )
        # Pinocchio's joint order -> MuJoCo's qpos / dof addresses.
        self.qpos_index = np.array([first.jnt_qposadr[first.joint(j).id] for j in robot.joint_names])
        self.dof_index = np.array([first.jnt_dofadr[first.joint(j).id] for j in robot.joint_names])
        self.actuator_index = np.array([first.actuator(f"motor:{j}").id for j in robot.joint_names])
        self.datas = [mujoco.MjData(m) for m in self.models]
        self._scratch: dict = {}  # phase -> MjData for acceleration()
        self.phase = 0
        self.data = self.datas[0]
        self.model = self.models[0]

    # -- building ----------------------------------------------------------------------------

    def _payload_body(self, frame: str) -> str:
        """Name of the MuJoCo body a payload frame belongs to (a link, or a joint's child link)."""
        robot = self.robot
        frame_data = robot.model.frames[robot.frame_id(frame)]
        import pinocchio as pin

        if frame_data.type == pin.FrameType.BODY:
            return frame
        if frame in self._child_link:
            return self._child_link[frame]
        raise ModelError(
            f"payload frame '{frame}' is neither a link nor a joint of {robot.urdf_path.name}; "
            "attach the payload to a link"
        )

    def _compile(self, active: tuple[int, ...]):
        mujoco = self._mj
        try:
            spec = mujoco.MjSpec.from_string(self.urdf)
        except Exception as exc:  # MuJoCo raises ValueError with its parser's message
            raise ModelError(f"{self.robot.urdf_path}: MuJoCo could not compile it ({exc})") from exc
        for i in active:
            payload = self.payloads[i].payload
            parent = spec.body(self._payload_body(payload.frame))
            inertia = np.asarray(payload.inertia, dtype=float)
            body = parent.add_body(name=f"payload:{payload.name}:{i}")
            body.explicitinertial = True
            body.mass = float(payload.mass)
            body.ipos = list(payload.com)
            body.fullinertia = [
                inertia[0, 0],
                inertia[1, 1],
                inertia[2, 2],
                inertia[0, 1],
                inertia[0, 2],
                inertia[1, 2],
            ]
        for k, name in enumerate(self.robot.joint_names):
            joint = spec.joint(name)
            if self._armature is not None:
                joint.armature = float(self._armature[k])
            if self._damping is not None:
                # (MuJoCo 3.5+: [linear, polynomial terms]; older: a scalar)
                if np.ndim(joint.damping):
                    joint.damping = [float(self._damping[k])] + [0.0] * (len(joint.damping) - 1)
                else:
                    joint.damping = float(self._damping[k])
            joint.frictionloss = 0.0 if self._frictionloss is None else float(self._frictionloss[k])
            motor = spec.add_actuator(name=f"motor:{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            motor.gear[0] = 1.0
            limit = self.torque_limits[k]
            if math.isfinite(limit):
                motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
                motor.ctrlrange = [-limit, limit]
            else:
                motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        try:
            model = spec.compile()
        except Exception as exc:
            raise ModelError(f"{self.robot.urdf_path}: MuJoCo could not compile it ({exc})") from exc
        options = model.opt
        options.timestep = float(self.settings.timestep)
        options.integrator = {
            "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
            "rk4": mujoco.mjtIntegrator.mjINT_RK4,
            "euler": mujoco.mjtIntegrator.mjINT_EULER,
        }[self.settings.integrator]
        options.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
        if not self.settings.contacts:
            options.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        return model

    # -- running -----------------------------------------------------------------------------

    @property
    def timestep(self) -> float:
        """MuJoCo's step [s]."""
        return self.settings.timestep

    def reset(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Start at positions ``q`` [rad] and velocities ``dq`` [rad/s] (shape (nv,)), phase 0, t = 0."""
        self.phase = 0
        self.model, self.data = self.models[0], self.datas[0]
        self._mj.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos_index] = q
        self.data.qvel[self.dof_index] = dq
        self._mj.mj_forward(self.model, self.data)

    def set_phase(self, index: int) -> None:
        """Switch to payload phase ``index``, carrying the state over (attach / detach)."""
        if index == self.phase:
            return
        old, new = self.data, self.datas[index]
        self._mj.mj_resetData(self.models[index], new)
        new.qpos[:] = old.qpos
        new.qvel[:] = old.qvel
        new.qacc_warmstart[:] = old.qacc_warmstart
        new.ctrl[:] = old.ctrl
        new.time = old.time
        self.phase, self.model, self.data = index, self.models[index], new

    @property
    def q(self) -> np.ndarray:
        """Joint positions [rad] in adaptrack's joint order, shape (nv,) (a copy)."""
        return self.data.qpos[self.qpos_index]

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities [rad/s] in adaptrack's joint order, shape (nv,) (a copy)."""
        return self.data.qvel[self.dof_index]

    def set_torque(self, tau: np.ndarray) -> None:
        """Command the motors [N m], shape (nv,); MuJoCo clips at ``ctrlrange``."""
        self.data.ctrl[self.actuator_index] = tau

    def applied_torque(self, tau: np.ndarray) -> np.ndarray:
        """The torque the motors apply for a command ``tau``: clipped at :attr:`torque_limits`."""
        limits = self.torque_limits
        return np.minimum(np.maximum(tau, -limits), limits)  # (np.clip's result, a third of its cost)

    def step(self, count: int = 1) -> None:
        """Advance MuJoCo by ``count`` steps of ``timestep`` with the held command."""
        mj_step, model, data = self._mj.mj_step, self.model, self.data
        for _ in range(count):
            mj_step(model, data)

    def native_io(self) -> np.ndarray | None:
        """The addresses a C++ loop steps this plant by in the current phase, or ``None`` (not found).

        ``[mj_step, model, data, qpos, qvel, ctrl, qpos index, dof index, actuator index, torque
        limits]`` (dtype uintp; ``adaptrack_stepped_loop`` in ``_native.cpp``): MuJoCo's own
        ``mj_step`` from its shared library, the current phase's ``MjModel`` / ``MjData`` and
        the data's arrays; valid until the next :meth:`set_phase` (the plant keeps the arrays).
        """
        step = _mj_step_address()
        if step is None:
            return None
        model, data = self.model, self.data
        keep = self.__dict__.get("_io_arrays")
        if keep is None:
            keep = self._io_arrays = tuple(
                np.ascontiguousarray(a, dtype=t)
                for a, t in (
                    (self.qpos_index, np.int64),
                    (self.dof_index, np.int64),
                    (self.actuator_index, np.int64),
                    (self.torque_limits, np.float64),
                )
            )
        arrays = [data.qpos, data.qvel, data.ctrl]
        if any(a.dtype != np.float64 or not a.flags.c_contiguous for a in arrays):
            return None
        # (``_address``: the bindings' address of the wrapped mjModel / mjData, for foreign code)
        addresses = [step, model._address, data._address, *(a.ctypes.data for a in arrays)]
        return np.array(addresses + [a.ctypes.data for a in keep], dtype=np.uintp)

    def acceleration(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, phase: int | None = None) -> np.ndarray:
        r"""MuJoCo's :math:`\ddot q` [rad/s^2] at a state for a motor command (``mj_forward``), shape (nv,).

        The plant's running state is left untouched (a scratch ``MjData`` of the phase is used).
        """
        index = self.phase if phase is None else phase
        model = self.models[index]
        scratch = self._scratch.get(index)
        if scratch is None:
            scratch = self._scratch[index] = self._mj.MjData(model)
        scratch.qpos[self.qpos_index] = q
        scratch.qvel[self.dof_index] = dq
        scratch.ctrl[self.actuator_index] = tau
        self._mj.mj_forward(model, scratch)
        return scratch.qacc[self.dof_index].copy()


_MJ_STEP: list[int | None] = []


def _mj_step_address() -> int | None:
    """The address of ``mj_step`` in the shared library of the installed mujoco package (``None``: not found)."""
    if not _MJ_STEP:
        import ctypes
        from pathlib import Path

        import mujoco

        found = None
        folder = Path(mujoco.__file__).parent
        for path in sorted(
            [*folder.glob("libmujoco.so*"), *folder.glob("libmujoco*.dylib"), *folder.glob("mujoco.dll")]
        ):
            try:
                found = ctypes.cast(ctypes.CDLL(str(path)).mj_step, ctypes.c_void_p).value
            except (OSError, AttributeError):
                continue
            if found:
                break
        _MJ_STEP.append(found)
    return _MJ_STEP[0]


def mujoco_plant_for(sim, settings, coulomb):
    """Check ``settings`` against ``sim`` and build its MuJoCo plant: ``(settings, plant)``.

    Raises:
        InvalidParameter: The MuJoCo plant needs the sampled mode, no smoothed Coulomb term, a
            timestep dividing ``dt``, a ctrlrange to saturate at. ``ctrlrange=None`` becomes the
            simulation's ``saturation``.
    """
    if sim.mode != "sampled":
        raise InvalidParameter("the MuJoCo plant runs the controller sampled: mode must be 'sampled'")
    if coulomb is not None:
        raise InvalidParameter("coulomb is the Pinocchio plant's smoothed friction; MuJoCo's is frictionloss")
    ratio = sim.dt / settings.timestep
    if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
        raise InvalidParameter(f"timestep {settings.timestep:g} s must divide the logging step dt = {sim.dt:g} s")
    if settings.ctrlrange is None:  # like the Pinocchio plant: clipped only when saturation is asked for
        settings = replace(settings, ctrlrange=bool(sim.saturation))
    if sim.saturation and not settings.ctrlrange:
        raise InvalidParameter("saturation: the MuJoCo plant clips at its ctrlrange, which is off")
    events = [step * sim.dt for step in sim.plant.phase_steps]
    if settings.armature is None and sim.plant.armature is not None:
        settings = replace(settings, armature=tuple(sim.plant.armature))
    return settings, MujocoPlant(sim.robot, sim.plant.payloads, settings, event_times=events)
