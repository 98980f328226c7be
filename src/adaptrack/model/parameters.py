r"""Dynamic parameters: names, the full parameter vector, and parameterizations.

The full parameter vector :math:`\theta` of an arm with :math:`n` moving bodies and :math:`n`
joints holds, per body, the ten inertial parameters in Pinocchio's order (about the joint frame
origin, in the joint frame's axes)

.. math:: [m,\ m c_x,\ m c_y,\ m c_z,\ I_{xx},\ I_{xy},\ I_{yy},\ I_{xz},\ I_{yz},\ I_{zz}]

followed by one viscous friction coefficient per joint. Each entry has a stable readable name,
``<link>.<param>`` (``panda_link7.mc_z``) or ``<joint>.viscous`` (``panda_joint7.viscous``).

Two optional per-joint blocks can be appended (off by default, so the default layout never
changes): ``<joint>.coulomb`` (:math:`f_c`, the column :math:`\tanh(\dot q/\varepsilon)`,
``ParameterSpace(..., coulomb=True)``) and ``<joint>.armature`` (rotor inertia reflected to the
joint, the column :math:`\ddot q_r`, ``armature=True``). Order: inertial, viscous, coulomb,
armature.

A :class:`Parameterization` says which combinations the controller adapts. Every one is affine,

.. math:: \theta = \theta_{\mathrm{known}} + P\,\phi,

with :math:`\phi` the adapted vector, so that the adapted regressor is :math:`Y P` and the
torque of the known part is :math:`Y\theta_{\mathrm{known}}`. Full, subset, payload-only and
lumped parameterizations are special cases; laws of later versions (base parameters, physically
consistent adaptation) use the same form.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from adaptrack.errors import InvalidParameter, NameNotFound

__all__ = [
    "DEFAULT_COULOMB_EPSILON",
    "INERTIAL_NAMES",
    "ParameterSpace",
    "Parameterization",
    "lumped_unexplained",
]

#: Pinocchio's order of the ten inertial parameters of one body (note I_xy before I_yy).
INERTIAL_NAMES = ("m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")
#: Default velocity scale [rad/s] of the smooth Coulomb column f_c tanh(q'/eps) (plant and model).
DEFAULT_COULOMB_EPSILON = 0.02


@dataclass(frozen=True)
class ParameterSpace:
    """Names and layout of the full parameter vector of one arm.

    Attributes:
        body_names: Link moved by each joint, in joint order.
        joint_names: Joint names, in velocity order.
    """

    body_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    coulomb: bool = False
    armature: bool = False
    coulomb_epsilon: float = DEFAULT_COULOMB_EPSILON

    def __post_init__(self) -> None:
        if not (math.isfinite(self.coulomb_epsilon) and self.coulomb_epsilon > 0):
            raise InvalidParameter(f"coulomb_epsilon must be a positive number of rad/s, got {self.coulomb_epsilon}")

    @classmethod
    def for_robot(
        cls, robot, *, coulomb: bool = False, armature: bool = False, coulomb_epsilon: float = DEFAULT_COULOMB_EPSILON
    ) -> ParameterSpace:
        """The parameter space of a :class:`~adaptrack.model.robots.Robot` (optional joint blocks off)."""
        return cls(tuple(robot.body_names), tuple(robot.joint_names), coulomb, armature, float(coulomb_epsilon))

    @property
    def n_joint_blocks(self) -> int:
        """Number of per-joint blocks after the inertial part (viscous, then optional ones)."""
        return 1 + int(self.coulomb) + int(self.armature)

    @property
    def joint_blocks(self) -> tuple[str, ...]:
        """Suffixes of the per-joint blocks, in order (``viscous``, ``coulomb``, ``armature``)."""
        return ("viscous",) + (("coulomb",) if self.coulomb else ()) + (("armature",) if self.armature else ())

    def block_slice(self, suffix: str) -> slice:
        """Slice of one per-joint block (``"viscous"``, ``"coulomb"``, ``"armature"``)."""
        k = self.joint_blocks.index(suffix)
        nj = len(self.joint_names)
        return slice(self.n_inertial + k * nj, self.n_inertial + (k + 1) * nj)

    @property
    def n_bodies(self) -> int:
        """Number of moving bodies."""
        return len(self.body_names)

    @property
    def n_inertial(self) -> int:
        """Number of inertial parameters (10 per body)."""
        return 10 * self.n_bodies

    @property
    def size(self) -> int:
        """Length of the full parameter vector."""
        return self.n_inertial + self.n_joint_blocks * len(self.joint_names)

    @property
    def names(self) -> tuple[str, ...]:
        """Name of every entry of the full parameter vector."""
        inertial = tuple(f"{body}.{p}" for body in self.body_names for p in INERTIAL_NAMES)
        joints = tuple(f"{joint}.{block}" for block in self.joint_blocks for joint in self.joint_names)
        return inertial + joints

    def index(self, name: str) -> int:
        """Position of ``name`` in the full vector; lists the names when unknown."""
        try:
            return self._index_map()[name]
        except KeyError:
            raise NameNotFound("parameter", name, self.names) from None

    def _index_map(self) -> dict[str, int]:
        cache = self.__dict__.get("_cached_index")
        if cache is None:
            cache = {n: i for i, n in enumerate(self.names)}
            object.__setattr__(self, "_cached_index", cache)
        return cache

    def body_slice(self, body_index: int) -> slice:
        """Slice of the ten parameters of body ``body_index`` (0-based, joint order)."""
        return slice(10 * body_index, 10 * body_index + 10)

    def theta_of(
        self,
        model: pin.Model,
        damping: np.ndarray | None = None,
        *,
        coulomb: np.ndarray | None = None,
        armature: np.ndarray | None = None,
    ) -> np.ndarray:
        """The full parameter vector of a Pinocchio model (inertias and joint damping).

        Args:
            model: Model whose ``inertias`` (joints 1..n) fill the inertial part.
            damping: Viscous coefficients [N m s/rad]; default ``model.damping``.
            coulomb: Coulomb coefficients [N m] (coulomb block only); default ``model.friction``.
            armature: Armatures [kg m^2] (armature block only); default ``model.armature``.

        Returns:
            Shape (size,).
        """
        if model.njoints - 1 != self.n_bodies:
            raise InvalidParameter(f"model has {model.njoints - 1} bodies, parameter space {self.n_bodies}")
        theta = np.empty(self.size)
        for j in range(self.n_bodies):
            theta[10 * j : 10 * j + 10] = model.inertias[j + 1].toDynamicParameters()
        theta[self.block_slice("viscous")] = model.damping if damping is None else damping
        if self.coulomb:
            theta[self.block_slice("coulomb")] = model.friction if coulomb is None else coulomb
        if self.armature:
            theta[self.block_slice("armature")] = model.armature if armature is None else armature
        return theta


@dataclass(frozen=True)
class Parameterization:
    r"""An affine map from adapted parameters to the full vector, :math:`\theta = \theta_k + P\phi`.

    Build one with :meth:`full`, :meth:`subset`, :meth:`payload_only` or :meth:`lumped`.

    Attributes:
        space: The full parameter space.
        names: Names of the adapted parameters, shape (p,).
        basis: :math:`P`, shape (space.size, p).
        known: :math:`\theta_k`, the held part, shape (space.size,).
        reading: :math:`L` with :math:`\phi = L\theta` on the parameterized set,
            shape (p, space.size); reads the adapted values off any full vector.
        columns: When :math:`P` only selects entries (full, subset, payload-only), their
            indices; ``None`` for a general basis. Lets the regressor skip a matrix product.
        kind: ``"full"``, ``"subset"``, ``"payload_only"``, ``"lumped"`` or ``"base"``.
        null_basis: For ``base``: an orthonormal basis of the directions of the full space that
            the regressor cannot see (shape (space.size, k)); :meth:`represents` ignores them.
            ``None`` for the other kinds.
    """

    space: ParameterSpace
    names: tuple[str, ...]
    basis: np.ndarray
    known: np.ndarray
    reading: np.ndarray
    columns: np.ndarray | None
    kind: str
    null_basis: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Number of adapted parameters."""
        return len(self.names)

    # -- constructors ---------------------------------------------------------------------------

    @classmethod
    def full(
        cls, space: ParameterSpace, *, friction: bool = True, known_theta: np.ndarray | None = None
    ) -> Parameterization:
        """Adapt every inertial parameter (and the viscous coefficients unless ``friction=False``).

        Args:
            space: Full parameter space.
            friction: Also adapt the viscous coefficients.
            known_theta: Values held for what is not adapted (the viscous coefficients when
                ``friction=False``); required then, since holding friction at zero would give the
                controller a model the URDF does not describe.
        """
        names = space.names if friction else space.names[: space.n_inertial]
        if friction:
            held = np.zeros(space.size)
        elif known_theta is None:
            raise InvalidParameter("full parameterization without friction needs known_theta")
        else:
            held = np.asarray(known_theta, float)
        return cls._selection(space, list(names), held, "full")

    @classmethod
    def subset(cls, space: ParameterSpace, names: Sequence[str], known_theta: np.ndarray) -> Parameterization:
        """Adapt the named entries; hold the others at ``known_theta``."""
        if len(names) == 0:
            raise InvalidParameter("a subset parameterization needs at least one parameter name")
        if len(set(names)) != len(names):
            raise InvalidParameter(f"parameter names repeated in subset: {list(names)}")
        return cls._selection(space, list(names), np.asarray(known_theta, float), "subset")

    @classmethod
    def payload_only(cls, space: ParameterSpace, body: str, known_theta: np.ndarray) -> Parameterization:
        """Adapt the ten inertial parameters of ``body`` (the link that carries the payload)."""
        if body not in space.body_names:
            raise NameNotFound("body", body, space.body_names)
        names = [f"{body}.{p}" for p in INERTIAL_NAMES]
        return cls._selection(space, names, np.asarray(known_theta, float), "payload_only")

    @classmethod
    def lumped(
        cls,
        space: ParameterSpace,
        combinations: Mapping[str, Mapping[str, float]],
        known_theta: np.ndarray,
    ) -> Parameterization:
        r"""Adapt linear combinations :math:`\phi_k = \sum_i L_{ki}\theta_i` of full parameters.

        A full parameter may enter several combinations (Slotine & Li's two-link
        :math:`a_1 = I_1 + m_1l_{c1}^2 + I_e + m_el_{ce}^2 + m_el_1^2` and
        :math:`a_2 = I_e + m_el_{ce}^2` share the second link's inertia); :math:`L` must have full
        row rank. The lift back to named parameters is the least-norm right inverse
        :math:`P = L^T(LL^T)^{-1}` (for disjoint combinations column :math:`k` is
        :math:`L_k^T/\|L_k\|^2`), and the held part is ``known_theta`` with the combined
        directions removed, so that :math:`L(\theta_k + P\phi) = \phi` exactly. Whether the
        combinations determine the torque (the regressor sees nothing of the involved parameters
        but the combinations) depends on the robot: :func:`lumped_unexplained` checks it.

        Example: the lesson's :math:`[J, b, h]` on ``lesson_link`` is
        ``{"J": {"link.I_yy": 1}, "b": {"joint.viscous": 1}, "h": {"link.mc_z": -9.81}}``
        (:math:`h = m g l = -g\,(m c_z)` since the centre of mass hangs at :math:`-l` on z).

        Args:
            space: Full parameter space.
            combinations: Adapted name -> {full parameter name: coefficient}.
            known_theta: Values held for everything outside the combinations.

        Raises:
            InvalidParameter: An empty combination, a zero or non-finite coefficient, or
                combinations that are linearly dependent (naming them).
        """
        if not combinations:
            raise InvalidParameter("a lumped parameterization needs at least one combination")
        names = tuple(combinations)
        reading = np.zeros((len(combinations), space.size))
        for k, (name, terms) in enumerate(combinations.items()):
            if not terms:
                raise InvalidParameter(f"lumped parameter '{name}' has no terms")
            for full_name, coefficient in terms.items():
                i = space.index(full_name)
                if not np.isfinite(coefficient) or coefficient == 0.0:
                    raise InvalidParameter(f"coefficient of '{full_name}' in '{name}' must be finite and non-zero")
                reading[k, i] = float(coefficient)
        gram = reading @ reading.T
        if np.count_nonzero(gram - np.diag(np.diag(gram))) == 0:
            basis = (reading / np.sum(reading**2, axis=1, keepdims=True)).T  # disjoint: the exact diagonal case
        else:
            singular = np.linalg.svd(reading, compute_uv=False)
            if singular[-1] <= 1e-10 * singular[0]:
                raise InvalidParameter(f"lumped combinations are linearly dependent: {_dependent(reading, names)}")
            basis = np.linalg.solve(gram, reading).T  # L^T (L L^T)^-1, the least-norm lift
        known = np.asarray(known_theta, float)
        known = known - basis @ (reading @ known)
        return cls(space, names, basis, known, reading, None, "lumped")

    @classmethod
    def base(cls, space: ParameterSpace, base, known_theta: np.ndarray | None = None) -> Parameterization:
        r"""Adapt the base parameters :math:`\phi_b = K	heta` (minimal identifiable combinations).

        ``base`` is a :class:`~adaptrack.model.identifiability.BaseParameters` of this space (from
        :func:`~adaptrack.model.identifiability.base_parameters`). :math:`P` selects the base
        (independent) columns, so :math:`YP` is a column selection of the regressor and
        :math:`Y P K	heta = Y	heta` for every state: the controller's model is exact for
        *any* true :math:`	heta` of the analysed columns (payloads included).

        Args:
            space: Full parameter space (must be ``base.space``).
            base: The base parameterization.
            known_theta: Values held for columns left out of the analysis (e.g. friction when
                the base was computed with ``friction=False``); required then.
        """
        if base.space != space:
            raise InvalidParameter("base parameters were computed for another parameter space")
        analysed = np.zeros(space.size, dtype=bool)
        analysed[np.asarray(base.columns, dtype=int)] = True
        if analysed.all():
            held = np.zeros(space.size)
        elif known_theta is None:
            raise InvalidParameter("base parameters of a subset of the columns need known_theta for the rest")
        else:
            held = np.asarray(known_theta, float).copy()
            if held.shape != (space.size,):
                raise InvalidParameter(f"known parameter vector must have shape ({space.size},), got {held.shape}")
            held[analysed] = 0.0
        columns = np.asarray(base.independent, dtype=int)
        basis = np.zeros((space.size, columns.size))
        basis[columns, np.arange(columns.size)] = 1.0
        return cls(
            space,
            tuple(base.names),
            basis,
            held,
            np.asarray(base.K, float).copy(),
            columns,
            "base",
            np.asarray(base.null_basis, float).copy(),
        )

    @classmethod
    def _selection(cls, space: ParameterSpace, names: list[str], held: np.ndarray, kind: str):
        if held.shape != (space.size,):
            raise InvalidParameter(f"known parameter vector must have shape ({space.size},), got {held.shape}")
        columns = np.array([space.index(n) for n in names], dtype=int)
        basis = np.zeros((space.size, len(names)))
        basis[columns, np.arange(len(names))] = 1.0
        known = held.copy()
        known[columns] = 0.0
        return cls(space, tuple(names), basis, known, basis.T.copy(), columns, kind)

    # -- maps -----------------------------------------------------------------------------------

    def to_full(self, phi: np.ndarray) -> np.ndarray:
        r""":math:`\theta = \theta_k + P\phi`."""
        return self.known + self.basis @ np.asarray(phi, float)

    def from_full(self, theta: np.ndarray) -> np.ndarray:
        r""":math:`\phi = L\theta`: the adapted values that a full vector implies."""
        return self.reading @ np.asarray(theta, float)

    def represents(self, theta: np.ndarray, atol: float = 1e-10) -> bool:
        """Whether ``theta`` lies in the parameterized set (so the controller's model is exact)."""
        theta = np.asarray(theta, float)
        residual = self.to_full(self.from_full(theta)) - theta
        if self.null_basis is not None and self.null_basis.size:
            # Directions the regressor cannot see do not make the model inexact.
            residual = residual - self.null_basis @ (self.null_basis.T @ residual)
            atol = atol * max(1.0, float(np.max(np.abs(theta))))
        return bool(np.allclose(residual, 0.0, rtol=0.0, atol=atol))

    def unrepresented(self, theta: np.ndarray, null_basis: np.ndarray | None, *, rtol: float = 1e-9) -> tuple[str, ...]:
        r"""Names through which ``theta`` differs from the parameterized set in a way the torque shows.

        The residual :math:`r = \theta_k + PL\theta - \theta` with its part in the regressor's null
        space (``null_basis``, shape (space.size, k): directions of zero torque at every state)
        removed; empty when the controller's model can equal ``theta`` in the identifiable sense.

        Args:
            theta: A full parameter vector, shape (space.size,).
            null_basis: Orthonormal basis of the unseen directions, or ``None``.
            rtol: Tolerance relative to the largest entry of ``theta``.
        """
        theta = np.asarray(theta, float)
        residual = self.to_full(self.from_full(theta)) - theta
        if null_basis is not None and null_basis.size:
            residual = residual - null_basis @ (null_basis.T @ residual)
        scale = max(1.0, float(np.max(np.abs(theta))))
        return tuple(self.space.names[i] for i in np.flatnonzero(np.abs(residual) > rtol * scale))

    def adapted_regressor(self, regressor_full: np.ndarray) -> np.ndarray:
        """:math:`Y P` from the full regressor, shape (nv, p)."""
        if self.columns is not None:
            return regressor_full[:, self.columns]
        return regressor_full @ self.basis

    def index(self, name: str) -> int:
        """Position of an adapted parameter."""
        try:
            return self.names.index(name)
        except ValueError:
            raise NameNotFound("adapted parameter", name, self.names) from None


def _dependent(reading: np.ndarray, names: Sequence[str]) -> str:
    """The linear relation among the rows of ``reading``, e.g. ``1 * a1 - 1 * a2 - 1 * a3 = 0``."""
    relation = np.linalg.svd(reading.T)[2][-1]
    relation = relation / relation[np.argmax(np.abs(relation))]
    terms = [f"{c:+.6g} * {n}" for c, n in zip(relation, names) if abs(c) > 1e-9]
    return " ".join(terms).lstrip("+") + " = 0 (give independent combinations)"


def lumped_unexplained(param: Parameterization, null_basis: np.ndarray, *, rtol: float = 1e-8) -> tuple[str, ...]:
    r"""Parameters through which the torque depends on more than the lumped combinations.

    Within the parameters that enter the combinations, every direction :math:`d` with
    :math:`Ld = 0` must be invisible to the regressor (:math:`Yd = 0` for every state, i.e. in
    the span of ``null_basis``); otherwise the least-norm lift puts a value on a direction the
    dynamics feel and the controller's model is not what the combinations say.

    Args:
        param: A ``lumped`` parameterization.
        null_basis: Orthonormal basis of the directions the regressor cannot see, shape
            (space.size, k) (:attr:`~adaptrack.model.identifiability.BaseParameters.null_basis`).
        rtol: Tolerance relative to the largest entry.

    Returns:
        The names left unexplained (empty when the combinations determine the torque).
    """
    involved = np.flatnonzero(np.any(param.reading != 0.0, axis=0))
    local = param.reading[:, involved]
    _, singular, vt = np.linalg.svd(local)
    rank = int(np.sum(singular > 1e-10 * singular[0]))
    free = np.zeros((param.space.size, vt.shape[0] - rank))
    free[involved] = vt[rank:].T  # directions within the involved parameters that L does not read
    if free.shape[1] == 0:
        return ()
    if null_basis is not None and null_basis.size:
        free = free - null_basis @ (null_basis.T @ free)
    seen = np.max(np.abs(free), axis=1) > rtol
    return tuple(param.space.names[i] for i in np.flatnonzero(seen))
