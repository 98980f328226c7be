"""Rigid bodies: the realizability check Pinocchio does not make, on URDF links and on payloads.

Pinocchio accepts non-physical inertias (negative mass, triangle-inequality violations) without
complaint; :func:`check_rigid_body` refuses them with an
:class:`~adaptrack.errors.InvalidInertia` naming the link. :class:`Payload` is a rigid body
attached to a frame of a robot, checked the same way.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from adaptrack.errors import InvalidInertia, ModelError

__all__ = ["Payload", "check_model_inertias", "check_rigid_body", "check_urdf_links"]


def check_rigid_body(name: str, mass: float, inertia_com: np.ndarray, *, rtol: float = 1e-6) -> None:
    r"""Check that (mass, inertia about the CoM) is a realizable rigid body.

    A rigid body has :math:`m > 0`, a symmetric positive-definite rotational inertia about its
    centre of mass, and principal moments that satisfy the triangle inequality
    :math:`I_i + I_j \ge I_k` (equivalently, a positive semidefinite second moment of mass).

    Args:
        name: Link or payload name used in the error message.
        mass: Mass in [kg].
        inertia_com: Rotational inertia about the centre of mass in [kg m^2], shape (3, 3).
        rtol: Relative tolerance (to the trace) for rounding in URDF files.

    Raises:
        InvalidInertia: Naming ``name`` and the violated condition.
    """
    inertia_com = np.asarray(inertia_com, dtype=float)
    if inertia_com.shape != (3, 3):
        raise InvalidInertia(name, f"inertia must be 3x3, got shape {inertia_com.shape}")
    if not (np.isfinite(mass) and np.all(np.isfinite(inertia_com))):
        raise InvalidInertia(name, "mass and inertia must be finite")
    if mass <= 0.0:
        raise InvalidInertia(name, f"mass must be > 0 kg, got {mass:g}")
    if not np.allclose(inertia_com, inertia_com.T, rtol=0.0, atol=1e-12 + rtol * abs(np.trace(inertia_com))):
        raise InvalidInertia(name, "inertia matrix is not symmetric")
    moments = np.linalg.eigvalsh(0.5 * (inertia_com + inertia_com.T))
    if moments[0] <= 0.0:
        raise InvalidInertia(
            name, f"inertia about the CoM is not positive definite (principal moments {_fmt(moments)})"
        )
    tol = rtol * float(np.sum(moments))
    a, b, c = moments
    if a + b < c - tol:
        raise InvalidInertia(
            name,
            f"principal moments {_fmt(moments)} violate the triangle inequality ({a:.6g} + {b:.6g} < {c:.6g})",
        )


def _fmt(values: Iterable[float]) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"


def _number(urdf_path: Path, link: str, element: str, attribute: str, text: str) -> float:
    """A URDF attribute as a finite float, or a :class:`ModelError` naming where it is."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ModelError(
            f"{urdf_path}: link '{link}': <{element} {attribute}=\"{text}\">: "
            "expected a finite number (SI units, no suffix)"
        )
    return value


def urdf_mimic_joints(urdf_path: Path) -> dict[str, str]:
    """``{joint: the joint it mimics}`` for every ``<mimic>`` tag of a URDF.

    Pinocchio builds a mimic joint as an independent joint, so the coupling is lost: a mimic
    joint must be locked to be used (the grippers of the example-robot-data arms are).

    Raises:
        ModelError: The file is not valid XML.
    """
    try:
        root = ET.parse(urdf_path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"{urdf_path}: not valid XML ({exc})") from exc
    return {
        joint.get("name", "?"): mimic.get("joint", "?")
        for joint in root.iter("joint")
        if (mimic := joint.find("mimic")) is not None
    }


def check_urdf_links(urdf_path: Path) -> None:
    """Check every ``<inertial>`` of a URDF: Pinocchio merges and accepts them unchecked.

    Raises:
        ModelError: The file is not valid XML.
        InvalidInertia: Naming the first link that is not a realizable rigid body.
    """
    try:
        root = ET.parse(urdf_path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"{urdf_path}: not valid XML ({exc})") from exc
    check_urdf_axes(urdf_path, root)
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass_el = inertial.find("mass")
        inertia_el = inertial.find("inertia")
        mass = _number(urdf_path, name, "mass", "value", mass_el.get("value", "0")) if mass_el is not None else 0.0
        values = {k: 0.0 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        if inertia_el is not None:
            for key in values:
                values[key] = _number(urdf_path, name, "inertia", key, inertia_el.get(key, "0"))
        inertia = np.array(
            [
                [values["ixx"], values["ixy"], values["ixz"]],
                [values["ixy"], values["iyy"], values["iyz"]],
                [values["ixz"], values["iyz"], values["izz"]],
            ]
        )
        if mass == 0.0 and not np.any(inertia):
            continue  # a massless frame link (e.g. "world" or a tool frame)
        check_rigid_body(f"link {name}", mass, inertia)


def check_urdf_axes(urdf_path: Path, root) -> None:
    """Every moving joint's ``<axis xyz>``: three finite numbers, not the zero vector.

    Pinocchio would normalize a zero axis into NaN (a joint that moves along nothing), and
    the closed loop's Jacobian would then be NaN.

    Raises:
        ModelError: Naming the joint and its axis.
    """
    for joint in root.iter("joint"):
        if joint.get("type") not in ("revolute", "continuous", "prismatic"):
            continue
        axis = joint.find("axis")
        if axis is None:
            continue  # URDF's default axis, (1, 0, 0)
        name, text = joint.get("name", "?"), axis.get("xyz", "1 0 0")
        try:
            values = [float(v) for v in text.split()]
        except ValueError:
            values = []
        where = f"{urdf_path}: joint '{name}': <axis xyz=\"{text}\">"
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise ModelError(f"{where}: expected three finite numbers")
        if math.sqrt(sum(v * v for v in values)) < 1e-9:
            raise ModelError(f'{where}: the axis is the zero vector; give a direction (e.g. "0 0 1")')


def check_model_inertias(model: pin.Model, body_names: Sequence[str]) -> None:
    """Check the (merged) inertia of every body of ``model``, named by ``body_names``."""
    for joint_id in range(1, model.njoints):
        inertia = model.inertias[joint_id]
        check_rigid_body(body_names[joint_id - 1], inertia.mass, inertia.inertia)


@dataclass(frozen=True)
class Payload:
    r"""A rigid payload attached to a frame of the robot.

    Attributes:
        frame: Name of the frame the payload is rigidly attached to.
        mass: Mass in [kg].
        com: Centre of mass in the frame's coordinates in [m], shape (3,).
        inertia: Rotational inertia about the centre of mass, in the frame's axes, in
            [kg m^2], shape (3, 3).
        shape: Optional primitive the payload was made from, for drawing:
            ``("box", (x, y, z))``, ``("sphere", (r,))``, ``("cylinder", (r, length))``.
        name: A label for reports.
    """

    frame: str
    mass: float
    com: tuple[float, ...] = (0.0, 0.0, 0.0)  # 3 entries (checked)
    inertia: tuple[tuple[float, float, float], ...] | np.ndarray = ((0.0,) * 3,) * 3  # stored as tuples
    shape: tuple[str, tuple[float, ...]] | None = None
    name: str = "payload"

    def __post_init__(self) -> None:
        object.__setattr__(self, "com", tuple(float(x) for x in np.asarray(self.com, float).ravel()))
        inertia = np.asarray(self.inertia, dtype=float)
        if inertia.shape == (3,):
            inertia = np.diag(inertia)
        object.__setattr__(self, "inertia", tuple(tuple(float(x) for x in row) for row in inertia))
        if len(self.com) != 3:
            raise InvalidInertia(self.name, f"com must have 3 entries, got {len(self.com)}")
        check_rigid_body(self.name, float(self.mass), inertia)

    @classmethod
    def box(cls, frame: str, mass: float, size: Sequence[float], com=(0.0, 0.0, 0.0), name="payload"):
        """A solid box of edge lengths ``size`` [m] (frame-aligned) centred at ``com``."""
        size = tuple(float(s) for s in size)
        _positive(name, "size", size, 3)
        inertia = pin.Inertia.FromBox(float(mass), *size).inertia if mass > 0 else np.zeros((3, 3))
        return cls(frame, mass, com, inertia, ("box", size), name)

    @classmethod
    def sphere(cls, frame: str, mass: float, radius: float, com=(0.0, 0.0, 0.0), name="payload"):
        """A solid sphere of radius ``radius`` [m] centred at ``com``."""
        _positive(name, "radius", (float(radius),), 1)
        inertia = pin.Inertia.FromSphere(float(mass), float(radius)).inertia if mass > 0 else np.zeros((3, 3))
        return cls(frame, mass, com, inertia, ("sphere", (float(radius),)), name)

    @classmethod
    def cylinder(cls, frame: str, mass: float, radius: float, length: float, com=(0.0, 0.0, 0.0), name="payload"):
        """A solid cylinder, axis along the frame's z, centred at ``com``."""
        _positive(name, "radius/length", (float(radius), float(length)), 2)
        inertia = (
            pin.Inertia.FromCylinder(float(mass), float(radius), float(length)).inertia
            if mass > 0
            else np.zeros((3, 3))
        )
        return cls(frame, mass, com, inertia, ("cylinder", (float(radius), float(length))), name)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """Rotational inertia about the CoM, shape (3, 3)."""
        return np.array(self.inertia)

    def spatial_inertia(self) -> pin.Inertia:
        """The payload's spatial inertia in its frame's coordinates."""
        return pin.Inertia(float(self.mass), np.array(self.com), self.inertia_matrix)


def _positive(name: str, what: str, values: Sequence[float], count: int) -> None:
    if len(values) != count or not all(math.isfinite(v) and v > 0 for v in values):
        raise InvalidInertia(name, f"{what} must be {count} positive number(s), got {list(values)}")
