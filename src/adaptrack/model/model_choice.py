r"""Which model a controller believes: the nominal URDF, the true plant, or a deliberately wrong one.

A comparison between an adaptive controller and a baseline means something only when it says
which model each one carries. The choices (scenario ``model:`` entry of every controller):

* ``nominal`` (default): the robot's URDF as loaded (no payload);
* ``true``: the plant itself, payloads included, one model per payload phase (the oracle);
* ``scaled: f``: every inertial parameter of every body times :math:`f` (mass, first moment
  and inertia; the centres of mass stay), joint friction unchanged;
* ``perturbed: {relative: r, seed: k}``: each body's ten parameters times
  :math:`(1 + r\xi)`, :math:`\xi \sim N(0, 1)` seeded by ``k``, then projected well inside the
  physical bodies: :math:`J(\theta) \succeq \mu J(\theta_{nominal})` with
  :math:`\mu` = :data:`PERTURBED_MARGIN` (0.25) for each body's pseudo-inertia :math:`J`;
* ``urdf: PATH``: another URDF of the same arm (same joints, in the same order);
* ``identified: identification.json``: the model identified by ``adaptrack identify``
  (:func:`identified_model`: every body's identified inertia, the identified viscous and
  Coulomb friction).

Every model carries the scenario's gravity.
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from adaptrack.errors import InvalidParameter, ModelError
from adaptrack.model.physical import from_pseudo_inertia, min_eigenvalue, pseudo_inertia

__all__ = [
    "IDENTIFICATION_FORMAT",
    "PERTURBED_MARGIN",
    "ModelChoice",
    "ModelKind",
    "identified_model",
    "perturbed_model",
    "read_identification",
    "scaled_model",
]


class ModelKind(enum.Enum):
    """The kinds of controller model."""

    NOMINAL = "nominal"
    TRUE = "true"
    SCALED = "scaled"
    PERTURBED = "perturbed"
    URDF = "urdf"
    IDENTIFIED = "identified"


@dataclass(frozen=True)
class ModelChoice:
    r"""A controller's model, as declared.

    Attributes:
        kind: Which model.
        factor: ``scaled``: the factor :math:`f` (> 0).
        relative: ``perturbed``: the relative standard deviation :math:`r` (>= 0).
        seed: ``perturbed``: the seed of :math:`\xi`.
        urdf: ``urdf``: the path of the other URDF (absolute once resolved); ``identified``: the
            path of the identification.json.
    """

    kind: ModelKind = ModelKind.NOMINAL
    factor: float = 1.0
    relative: float = 0.0
    seed: int = 0
    urdf: Path | None = None

    def __post_init__(self) -> None:
        if self.kind is ModelKind.SCALED and not (math.isfinite(self.factor) and self.factor > 0):
            raise InvalidParameter(f"scaled: the factor must be > 0, got {self.factor}")
        if self.kind is ModelKind.PERTURBED and not (math.isfinite(self.relative) and self.relative >= 0):
            raise InvalidParameter(f"perturbed: relative must be >= 0, got {self.relative}")
        if self.kind in (ModelKind.URDF, ModelKind.IDENTIFIED) and self.urdf is None:
            raise InvalidParameter(f"{self.kind.value}: a path is needed")

    def as_dict(self) -> dict | str:
        """The choice as written in a scenario (for summary.json)."""
        if self.kind is ModelKind.SCALED:
            return {"scaled": self.factor}
        if self.kind is ModelKind.PERTURBED:
            return {"perturbed": {"relative": self.relative, "seed": self.seed}}
        if self.kind in (ModelKind.URDF, ModelKind.IDENTIFIED):
            return {self.kind.value: str(self.urdf)}
        return self.kind.value

    def build(self, robot, plant_models: Sequence[pin.Model] = ()) -> tuple[pin.Model, ...]:
        """The controller's model(s): one, or one per plant phase for ``true``.

        Args:
            robot: The nominal :class:`~adaptrack.model.robots.Robot` (its model carries the gravity).
            plant_models: The plant's true model of each payload phase (``true`` only).

        Raises:
            InvalidParameter: ``true`` without plant models.
            ModelError: ``urdf`` (or ``identified``) naming a file that is missing or describes another arm.
        """
        model = robot.model
        if self.kind is ModelKind.NOMINAL:
            return (model,)
        if self.kind is ModelKind.TRUE:
            if not plant_models:
                raise InvalidParameter("model 'true' needs the plant's models")
            return tuple(m.copy() for m in plant_models)
        if self.kind is ModelKind.SCALED:
            return (scaled_model(model, self.factor),)
        if self.kind is ModelKind.PERTURBED:
            return (perturbed_model(model, self.relative, self.seed),)
        assert self.urdf is not None  # the urdf and identified kinds name their file (checked at construction)
        if self.kind is ModelKind.IDENTIFIED:
            return (identified_model(robot, self.urdf),)
        return (_urdf_model(robot, self.urdf),)


def _with_body_parameters(model: pin.Model, thetas: np.ndarray) -> pin.Model:
    out = model.copy()
    for j, theta in enumerate(thetas, start=1):
        out.inertias[j] = pin.Inertia.FromDynamicParameters(np.asarray(theta, dtype=float))
    return out


def _body_parameters(model: pin.Model) -> np.ndarray:
    return np.array([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])


def scaled_model(model: pin.Model, factor: float) -> pin.Model:
    """A copy of ``model`` with every body's ten inertial parameters times ``factor``."""
    return _with_body_parameters(model, factor * _body_parameters(model))


#: ``perturbed`` bodies satisfy :math:`J(\theta) \succeq \mu J(\theta_{nominal})` with this :math:`\mu`:
#: every drawn body holds at least a quarter of the nominal body (its mass, and its mass along
#: every direction: the pseudo-inertia's eigenvalues in the nominal body's own scale), so no
#: drawn body is near-degenerate however large ``relative`` is.
PERTURBED_MARGIN = 0.25


def perturbed_model(
    model: pin.Model, relative: float, seed: int, *, margin: float = PERTURBED_MARGIN, floor: float = 1e-6
) -> pin.Model:
    r"""A copy with each parameter times :math:`(1 + r\xi)`, projected well inside the physical bodies.

    Per body, with the nominal pseudo-inertia :math:`J_0 = LL^T` (Cholesky), the drawn
    :math:`J` is expressed in the nominal's scale, :math:`W = L^{-1}JL^{-T}` (the nominal is
    :math:`I` there), and :math:`W`'s eigenvalues are clipped at ``margin``: the result obeys
    :math:`J \succeq \mu J_0` (the nearest such matrix in the Frobenius norm of that scale).
    A body that is not one in the nominal (massless, or degenerate: :math:`J_0` not positive
    definite) gets the eigenvalue floor ``floor`` times its largest eigenvalue instead.

    Args:
        model: The nominal model.
        relative: :math:`r`, relative standard deviation.
        seed: Seed of :math:`\xi \sim N(0, 1)`.
        margin: :math:`\mu`, in (0, 1]: the fraction of the nominal body every drawn body keeps.
        floor: Relative eigenvalue floor for bodies that are degenerate in the nominal.
    """
    if not 0.0 < margin <= 1.0:
        raise InvalidParameter(f"perturbed: margin must be in (0, 1], got {margin}")
    thetas = _body_parameters(model)
    xi = np.random.default_rng(seed).standard_normal(thetas.shape)
    perturbed = thetas * (1.0 + relative * xi)
    projected = np.empty_like(perturbed)
    for b, (nominal, theta) in enumerate(zip(thetas, perturbed)):
        J0 = pseudo_inertia(nominal)
        scale = np.linalg.eigvalsh(J0)
        if scale[0] > 1e-9 * max(scale[-1], 1e-300):
            L = np.linalg.cholesky(J0)
            W = np.linalg.solve(L, np.linalg.solve(L, pseudo_inertia(theta)).T)  # L^-1 J L^-T (symmetric)
            values, vectors = np.linalg.eigh(0.5 * (W + W.T))
            values = np.maximum(values, margin)
            projected[b] = from_pseudo_inertia(L @ ((vectors * values) @ vectors.T) @ L.T)
        else:
            values, vectors = np.linalg.eigh(pseudo_inertia(theta))
            values = np.maximum(values, floor * max(values[-1], 1e-12))
            projected[b] = from_pseudo_inertia((vectors * values) @ vectors.T)
    return _with_body_parameters(model, projected)


def _urdf_model(robot, path: Path) -> pin.Model:
    from adaptrack.model.robots import load_robot

    other = load_robot(path, list(robot.locked_joints), lock_positions=_lock_positions(robot))
    if other.joint_names != robot.joint_names:
        raise ModelError(f"{path}: joints {list(other.joint_names)} differ from the robot's {list(robot.joint_names)}")
    kinds, own = _joint_kinds(other.model), _joint_kinds(robot.model)
    for name, kind, expected in zip(robot.joint_names, kinds, own):
        if kind != expected:
            raise ModelError(
                f"{path}: joint '{name}' is {kind} here but {expected} in the robot's URDF "
                f"{robot.urdf_path}: the model must describe the same arm"
            )
    model = other.model
    model.gravity = robot.model.gravity
    return model


def _joint_kinds(model: pin.Model) -> list[str]:
    """Each joint's kind and axis, e.g. ``revolute about (0, 1, 0)``, ``prismatic along (0, 0, 1)``."""
    kinds = []
    for joint_id in range(1, model.njoints):
        short = model.joints[joint_id].shortname()  # JointModelRY, JointModelPZ, JointModelRevoluteUnaligned ...
        motion = "prismatic" if short.startswith("JointModelP") else "revolute"
        axis = model.joints[joint_id].extract().axis if "Unaligned" in short else None
        if axis is None:
            letter = short[-1]
            axis = {"X": (1, 0, 0), "Y": (0, 1, 0), "Z": (0, 0, 1)}.get(letter)
        word = "along" if motion == "prismatic" else "about"
        kinds.append(f"{motion} {word} ({', '.join(f'{float(v):.6g}' for v in axis)})" if axis is not None else short)
    return kinds


def _lock_positions(robot) -> dict[str, float] | None:
    if not robot.locked_joints or robot.lock_reference is None:
        return None
    full = pin.buildModelFromUrdf(str(robot.urdf_path))
    return {j: float(robot.lock_reference[full.joints[full.getJointId(j)].idx_q]) for j in robot.locked_joints}


#: The ``format`` of identification.json (written by :mod:`adaptrack.identify`).
IDENTIFICATION_FORMAT = "adaptrack.model.identifiability/1"


def read_identification(path: str | Path) -> dict:
    """The parsed file, checked to be an identification.json.

    Raises:
        ModelError: Missing, not JSON, or not an identification.json.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ModelError(f"{path}: identification file not found (write one with `adaptrack identify`)") from None
    except (OSError, ValueError) as exc:
        raise ModelError(f"{path}: not a readable JSON file ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != IDENTIFICATION_FORMAT or "model" not in data:
        raise ModelError(
            f"{path}: not an identification.json (expected format '{IDENTIFICATION_FORMAT}' with a 'model' section)"
        )
    return data


def identified_model(robot, path: str | Path) -> pin.Model:
    """A copy of the robot's model carrying the identified inertias and friction.

    Args:
        robot: The scenario's :class:`~adaptrack.model.robots.Robot` (its joints must be the file's).
        path: The identification.json.

    Returns:
        The model: inertias of every body from the file, ``damping`` = identified viscous
        coefficients, ``friction`` = identified Coulomb coefficients (where identified); the
        robot's gravity.

    Raises:
        ModelError: Another arm's file, or a least-squares-only estimate that is not physical.
    """
    data = read_identification(path)
    model_section = data["model"]
    joints = list(data.get("robot", {}).get("joints", []))
    if joints != list(robot.joint_names):
        raise ModelError(f"{path}: identified for joints {joints}, the scenario's robot has {list(robot.joint_names)}")
    bodies = model_section.get("bodies", {})
    model = robot.model.copy()
    for j, name in enumerate(robot.body_names, start=1):
        if name not in bodies:
            raise ModelError(f"{path}: model.bodies has no entry '{name}'")
        theta = np.asarray(bodies[name], dtype=float)
        if theta.shape != (10,) or not np.all(np.isfinite(theta)):
            raise ModelError(f"{path}: model.bodies.{name}: expected 10 finite numbers")
        if min_eigenvalue(theta) <= 0.0:
            raise ModelError(
                f"{path}: body '{name}' of the {model_section.get('estimate', '?')} estimate is not physical "
                f"(pseudo-inertia not positive definite); identify with --estimator consistent"
            )
        model.inertias[j] = pin.Inertia.FromDynamicParameters(theta)
    friction = model_section.get("friction", {})
    for key, target in (("viscous", "damping"), ("coulomb", "friction")):
        values = friction.get(key)
        if values is not None:
            setattr(model, target, np.array([float(values[j]) for j in robot.joint_names]))
    model.gravity = robot.model.gravity
    return model
