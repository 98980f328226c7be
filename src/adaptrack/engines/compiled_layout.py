"""The compiled workspaces as typed structures: header scalars, array fields and plan / law codes.

One float64 array (the *workspace*) holds everything the native loops (``_native.cpp``)
touch, a second one (the *law workspace*) the general loop's law constants and scratch. Each
is declared once here, as a class whose body lists, in order, its header scalars
(:class:`Scalar`: one slot each) and its array fields (:class:`Field`: a size given by the
dimensions). The header holds the scalars, then one slot per field with the field's offset in
the array (what the C++ side reads: ``enum Header`` / ``enum Field`` in ``_native.cpp``,
the typed views ``Slots`` in ``adaptrack/controller.hpp`` and ``LawSlots`` in
``adaptrack/laws.hpp``), then the fields one after another in the declared order. The
bridge checks the declaration against the library's numbering when it loads
(:func:`adaptrack.engines.native_bridge._layout`).

An instance (:class:`Workspace`, :class:`LawWorkspace`) owns the flat array (``.array``, what
the bridge gets), exposes each header scalar as a typed property (``w.dt = 1e-3``,
``w.plan``) and each field as a named NumPy view into the array (``w.gam[:] = ...``,
``w.lam`` of shape (nv, nv)); a field cannot be rebound, only written into.
:mod:`adaptrack.engines.compiled` and :mod:`adaptrack.engines.compiled_laws` build them.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, TypeVar, cast, overload

import numpy as np

__all__ = [
    "Field",
    "LawDims",
    "LawForm",
    "LawWorkspace",
    "Plan",
    "Scalar",
    "Workspace",
    "WorkspaceDims",
    "WorkspaceSpec",
]

T = TypeVar("T")


class Plan(enum.IntEnum):
    """The Pinocchio call plan of a workspace (its ``plan`` scalar; ``PLAN_*`` in the C++)."""

    BODY = 0  #: one whole body adapted: rnea + jointBodyRegressor + computeJointJacobian
    COLUMNS = 1  #: joint-torque regressors, the adapted parameters a column selection
    BASIS = 2  #: joint-torque regressors, the adapted parameters a general basis
    KNOWN = 3  #: nothing adapted (the fixed model): rnea of its model


class LawForm(enum.IntEnum):
    """The law of a law workspace (its ``law`` scalar; ``GLAW_*`` in ``adaptrack/laws.hpp``)."""

    GRADIENT = 0
    PHYSICAL = 1
    COMPOSITE = 2


class Scalar(Generic[T]):
    """A header scalar of a workspace: one float64 slot, read back as ``kind``.

    Args:
        kind: What reading it gives (``float``; ``int``, ``bool`` or an ``IntEnum`` for a
            count, a flag or a code, which the C++ side reads as the float's integer).
        doc: What it is.
    """

    def __init__(self, kind: type[T], doc: str):
        self.kind, self.doc, self.__doc__ = kind, doc, doc
        self.name, self.slot = "", -1

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> Scalar[T]: ...
    @overload
    def __get__(self, obj: _Flat, owner: type | None = None) -> T: ...
    def __get__(self, obj: _Flat | None, owner: type | None = None) -> Scalar[T] | T:
        if obj is None:
            return self
        value = float(obj.array[self.slot])
        kind: Any = self.kind
        return cast(T, kind(value) if kind is float else kind(int(value)))

    def __set__(self, obj: _Flat, value: float) -> None:
        obj.array[self.slot] = value


class Field:
    """An array field of a workspace: a view of ``size(dims)`` floats, reshaped to ``shape(dims)`` if given.

    Args:
        size: Its number of floats, from the workspace's dimensions.
        doc: What it holds.
        shape: Its natural shape (row-major, as the C++ side indexes it), or ``None`` (flat).
    """

    def __init__(self, size: Callable[[Any], int], doc: str, shape: Callable[[Any], tuple[int, ...]] | None = None):
        self.size, self.shape, self.doc, self.__doc__ = size, shape, doc, doc
        self.name, self.slot = "", -1

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name.rstrip("_")  # ``as_``: the C++ ``as``

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> Field: ...
    @overload
    def __get__(self, obj: _Flat, owner: type | None = None) -> np.ndarray: ...
    def __get__(self, obj: _Flat | None, owner: type | None = None) -> Field | np.ndarray:
        if obj is None:
            return self
        return obj.views[self.name]

    def __set__(self, obj: _Flat, value: object) -> None:
        raise AttributeError(f"'{self.name}' is a view of the workspace: write into it ({self.name}[...] = ...)")


@dataclass(frozen=True)
class WorkspaceSpec:
    """The declaration of one workspace: its header scalars and its fields, in order, and its codes.

    Header slot ``i`` holds scalar ``i``; slot ``len(scalars) + j`` the offset of field ``j``;
    the fields start at :attr:`header`, one after another.
    """

    scalars: tuple[Scalar, ...]
    fields: tuple[Field, ...]
    codes: tuple[int, ...]  # the plan or law codes (``Plan``, ``LawForm``), in order

    @property
    def header(self) -> int:
        """Header slots: the scalars and the fields' offsets (the first field's offset)."""
        return len(self.scalars) + len(self.fields)

    def slot(self, name: str) -> int:
        """The header slot of scalar ``name``, or of field ``name``'s offset."""
        entries: tuple[Scalar | Field, ...] = (*self.scalars, *self.fields)
        for i, entry in enumerate(entries):
            if entry.name == name:
                return i
        raise KeyError(f"no header scalar or field '{name}'")


def _declare(cls: type[_Flat], codes: type[enum.IntEnum]) -> None:
    """Collect ``cls``'s scalars and fields in the order of its body; number their header slots."""
    scalars = tuple(v for v in vars(cls).values() if isinstance(v, Scalar))
    fields = tuple(v for v in vars(cls).values() if isinstance(v, Field))
    entries: tuple[Scalar | Field, ...] = (*scalars, *fields)
    for slot, entry in enumerate(entries):
        entry.slot = slot
    cls.spec = WorkspaceSpec(scalars, fields, tuple(int(c) for c in codes))


class _Flat:
    """A declared workspace: the flat float64 array (offsets in its header) and a view per field."""

    spec: ClassVar[WorkspaceSpec]

    def __init__(self, dims: Any):
        spec = self.spec
        self.dims = dims
        self.sizes = {f.name: int(f.size(dims)) for f in spec.fields}
        self.size = spec.header + sum(self.sizes.values())
        self.array = np.zeros(self.size)
        self.offsets: dict[str, int] = {}
        self.views: dict[str, np.ndarray] = {}
        position = spec.header
        for f in spec.fields:
            size = self.sizes[f.name]
            self.array[f.slot] = self.offsets[f.name] = position
            view = self.array[position : position + size]
            self.views[f.name] = view if f.shape is None else view.reshape(f.shape(dims))
            position += size


# -- the controller's workspace -----------------------------------------------------------------------


@dataclass(frozen=True)
class WorkspaceDims:
    """The dimensions of a :class:`Workspace`.

    Args:
        nv: Joints.
        p: Adapted parameters.
        n_full: Columns of the full regressor (inertial + per-joint blocks).
        selection: Size of the parameterization's map (p column indices, or the f x p basis).
        gamma: Size of the gain (p for a diagonal one, p*p for a full one).
        n_internal: The law's internal states, after the estimates in the state (only the
            general loop of :mod:`adaptrack.engines.compiled_laws` runs laws that have them).
    """

    nv: int
    p: int
    n_full: int
    selection: int
    gamma: int
    n_internal: int = 0

    @property
    def n_state(self) -> int:
        """The RK4 state: [q, dq, phi_hat, the law's internal states]."""
        return 2 * self.nv + self.p + self.n_internal


class Workspace(_Flat):
    """The workspace of the native loops (one per :class:`~adaptrack.engines.compiled.CompiledGradient`).

    The declaration order below is the numbering the C++ side reads: do not reorder.
    """

    # header scalars (slots 0 .. 12)
    nv = Scalar(int, "Joints.")
    p = Scalar(int, "Adapted parameters.")
    f = Scalar(int, "Columns of the full regressor.")
    nin = Scalar(int, "Inertial columns of the full regressor (10 per body).")
    plan = Scalar(Plan, "The Pinocchio call plan (:class:`Plan`).")
    gamma_full = Scalar(bool, "The gain is a full p x p matrix (else its diagonal, negated, in ``gam``).")
    coul_eps = Scalar(float, "The controller's Coulomb columns' tanh(dq / eps) scale (0: no Coulomb columns).")
    armature = Scalar(bool, "The regressor has armature columns (ddq_r).")
    plant_eps = Scalar(float, "The plant's Coulomb friction's tanh scale (0: no plant Coulomb friction).")
    dt = Scalar(float, "The integration step [s].")
    period = Scalar(float, "The control period of the sampled loop [s].")
    saturation = Scalar(bool, "The plant saturates the torque at ``lim``.")
    bound = Scalar(float, "The divergence bound of the sampled and general loops (inf: finiteness only).")
    # fields (their offsets in slots 13 .. 44, the first at 45)
    x = Field(lambda d: d.n_state, "The state [q, dq, phi_hat, internal states] at the step.")
    xs = Field(lambda d: d.n_state, "The RK4 stage's state.")
    k = Field(lambda d: 4 * d.n_state, "The four RK4 slopes.", lambda d: (4, d.n_state))
    e = Field(lambda d: d.nv, "The position error q - q_d.")
    de = Field(lambda d: d.nv, "The velocity error dq - dq_d.")
    dq = Field(lambda d: d.nv, "The velocity the controller reads.")
    s = Field(lambda d: d.nv, "The sliding variable s = de + Lambda e.")
    dqr = Field(lambda d: d.nv, "The reference velocity dq_r = dq_d - Lambda e.")
    ddqr = Field(lambda d: d.nv, "The reference acceleration ddq_r = ddq_d - Lambda de.")
    v1 = Field(lambda d: d.nv, "The first polarized velocity (dq + dq_r / 4) / sqrt(2).")
    v2 = Field(lambda d: d.nv, "The second polarized velocity dq - dq_r / 4.")
    tau = Field(lambda d: d.nv, "The controller's torque at the stage.")
    tau0 = Field(lambda d: d.nv, "The torque at the step's first stage (the logged one).")
    eff = Field(lambda d: d.nv, "ABA's torque input: tau minus the plant's friction.")
    lam = Field(lambda d: d.nv * d.nv, "The gain Lambda.", lambda d: (d.nv, d.nv))
    kd = Field(lambda d: d.nv * d.nv, "The gain K_D.", lambda d: (d.nv, d.nv))
    gam = Field(lambda d: d.gamma, "The adaptation gain: the full Gamma (p x p, row-major), else -diag(Gamma).")
    known = Field(lambda d: d.n_full, "The known parameters theta_k (full regressor's columns).")
    sel = Field(lambda d: d.selection, "The parameterization's map: p column indices, or the f x p basis (row-major).")
    bpl = Field(lambda d: d.nv, "The plant's viscous friction coefficients.")
    fcpl = Field(lambda d: d.nv, "The plant's Coulomb friction coefficients.")
    th = Field(lambda d: d.n_full, "Scratch: the full estimate theta_hat (f).")
    g = Field(lambda d: d.n_full, "Scratch: Y^T s (f).")
    js = Field(lambda d: 6, "Scratch of the body plan: J s (6).")
    bkn = Field(lambda d: d.nv, "The known viscous coefficients (body and known plans).")
    as_ = Field(lambda d: 60, "Scratch of the body plan: 2 A1 - A2 (6 x 10).", lambda d: (6, 10))
    mq = Field(lambda d: d.nv, "The measured position (noisy loops).")
    mdq = Field(lambda d: d.nv, "The measured velocity (noisy loops).")
    tapp = Field(lambda d: d.nv, "The applied torque (after noise and saturation).")
    pend = Field(lambda d: d.p, "The sampled loop's pending estimates (taking effect at the next sample).")
    rate = Field(lambda d: d.p, "The sampled loop's held adaptation rate.")
    lim = Field(lambda d: d.nv, "The plant's torque limits (when ``saturation``).")


_declare(Workspace, Plan)


# -- the law workspace of the general loop (:mod:`adaptrack.engines.compiled_laws`) -----------------------


@dataclass(frozen=True)
class LawDims:
    """The dimensions of a :class:`LawWorkspace`.

    Args:
        nv: Joints.
        p: Adapted parameters.
        n_full: Columns of the full regressor.
        n_bodies: Adapted bodies of the physically consistent law (0 for the gradient law).
        n_viscous: Its adapted parameters outside the bodies (viscous, Coulomb, armature).
        n_inertial: Inertial columns of the momentum regressors of the composite law (10 per
            body; 0 for the other laws).
        n_internal: The law's internal states (the sampled loop's pending states and rate
            hold the estimates and those).
    """

    nv: int
    p: int
    n_full: int
    n_bodies: int
    n_viscous: int
    n_inertial: int = 0
    n_internal: int = 0

    @property
    def composite(self) -> bool:
        """The composite law's (its momentum regressors have inertial columns)."""
        return self.n_inertial > 0

    @property
    def aug(self) -> int:
        """The composite law's augmented regressors (the known part as one more column), else 0."""
        return self.nv * (self.p + 1) if self.composite else 0


class LawWorkspace(_Flat):
    """The law workspace of the general loop (one per :class:`~adaptrack.engines.compiled_laws.GeneralLoop`).

    The law's and the modifications' constants and the scratch of the modified laws, beside
    the controller's :class:`Workspace`. The declaration order below is the numbering the C++
    side reads: do not reorder.
    """

    # header scalars (slots 0 .. 14)
    law = Scalar(LawForm, "The law (:class:`LawForm`).")
    gamma_full = Scalar(bool, "The gradient law's gain is not diagonal.")
    sigma = Scalar(float, "The sigma-modification's leakage.")
    deadzone = Scalar(float, "The dead-zone on |s|.")
    bounds = Scalar(bool, "Per-parameter bounds (``lower``, ``upper``) apply.")
    sat_aware = Scalar(bool, "Saturation awareness: s zeroed on joints whose command is at ``satlim``.")
    nb = Scalar(int, "The physically consistent law's adapted bodies.")
    nvisc = Scalar(int, "Its adapted parameters outside the bodies.")
    vgamma = Scalar(float, "Its gain on those.")
    vlog = Scalar(bool, "Their rule is the log one.")
    ni = Scalar(int, "The composite law's internal states.")
    lf = Scalar(float, "Its filter bandwidth.")
    forget = Scalar(float, "Its forgetting factor.")
    kbound = Scalar(float, "Its bound on the gain P(t) (inf: none).")
    selection = Scalar(bool, "Its parameterization is a column selection (``csel``).")
    # fields (their offsets in slots 15 .. 50, the first at 51)
    yp = Field(lambda d: d.nv * d.p, "Scratch: the adapted regressor Y P (nv x p).", lambda d: (d.nv, d.p))
    tk = Field(lambda d: d.nv, "Scratch: the known torque.")
    sl = Field(lambda d: d.nv, "Scratch: the law's s (dead-zone, saturation awareness).")
    g = Field(lambda d: d.p, "Scratch (p).")
    t1 = Field(lambda d: d.p, "Scratch (p).")
    t2 = Field(lambda d: d.p, "Scratch (p).")
    gamma = Field(lambda d: d.p * d.p, "The gradient law's gain Gamma.", lambda d: (d.p, d.p))
    center = Field(lambda d: d.p, "The sigma-modification's center.")
    lower = Field(lambda d: d.p, "The per-parameter lower bounds.")
    upper = Field(lambda d: d.p, "The per-parameter upper bounds.")
    satlim = Field(lambda d: d.nv, "Saturation awareness's torque limits.")
    tcmd0 = Field(lambda d: d.nv, "The commanded torque at the step's first stage.")
    tapp0 = Field(lambda d: d.nv, "The applied torque at the step's first stage.")
    bidx = Field(lambda d: 10 * d.n_bodies, "The bodies' parameter indices.", lambda d: (d.n_bodies, 10))
    bgam = Field(lambda d: d.n_bodies, "The bodies' gains.")
    vidx = Field(lambda d: d.n_viscous, "The indices of the parameters outside the bodies.")
    eb = Field(lambda d: 160, "The pseudo-inertia basis (10 x 16).", lambda d: (10, 16))
    pinv = Field(lambda d: 160, "Its inverse map (16 x 10).", lambda d: (16, 10))
    m = Field(lambda d: 48, "Scratch of the physically consistent rate.")
    yf = Field(lambda d: d.nv * d.n_full, "Scratch: the full regressor (nv x f).", lambda d: (d.nv, d.n_full))
    baug = Field(
        lambda d: d.n_full * (d.p + 1) if d.composite else 0,
        "The composite law's [P_phi | theta_k] (f x (p + 1)).",
        lambda d: (d.n_full, d.p + 1) if d.composite else (0,),
    )
    ypm = Field(lambda d: d.nv * d.n_inertial, "Scratch: the momentum regressor (nv x inertial columns).")
    ybm = Field(lambda d: d.nv * d.n_inertial, "Scratch: its time derivative's part (nv x inertial columns).")
    ypa = Field(lambda d: d.aug, "Scratch: the augmented momentum regressor.")
    yba = Field(lambda d: d.aug, "Scratch: the augmented other regressor.")
    w = Field(lambda d: d.aug, "Scratch: the filtered regressor.")
    eps = Field(lambda d: d.nv, "Scratch: the prediction error.")
    r = Field(lambda d: d.nv, "The composite law's prediction-error weights.")
    psym = Field(lambda d: d.p * d.p if d.composite else 0, "Scratch: the symmetrized P.")
    pw = Field(lambda d: d.p * d.nv if d.composite else 0, "Scratch: P W^T.")
    csel = Field(lambda d: d.p if d.composite else 0, "The composite law's column selection (when ``selection``).")
    tlaw = Field(lambda d: d.nv, "Scratch: the law's torque.")
    pend = Field(lambda d: d.p + d.n_internal, "The sampled loop's pending states (estimates and internal ones).")
    rate = Field(lambda d: d.p + d.n_internal, "The sampled loop's held rate of those.")
    sup = Field(
        lambda d: d.nv * d.n_inertial // 10,
        "Which joints support each body (bodies x nv).",
        lambda d: (d.n_inertial // 10, d.nv),
    )
    grav = Field(lambda d: 3, "The gravity vector.")


_declare(LawWorkspace, LawForm)
