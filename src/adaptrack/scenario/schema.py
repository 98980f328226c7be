"""The scenario schema: strict pydantic models of every section of a scenario file.

Unknown keys are rejected, booleans are never numbers, floats are finite. Loading, line
numbers and messages live in :mod:`adaptrack.scenario.files`; the field-by-field reference is
``docs/scenarios.md``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

from pydantic import BeforeValidator, Field, create_model, field_validator, model_validator

from adaptrack.engines.plants import plant_entries
from adaptrack.io.tables import TABLE_FORMATS
from adaptrack.outputs.figures.registry import figure_names
from adaptrack.scenario.controller_schema import (
    AdaptationSpec,
    BaselineSpec,
    BaselineType,
    ControllerSpec,
    ControllerType,
    GainsSpec,
    GammaGroups,
    InitialEstimates,
    ModelField,
    ModelSpec,
    ParameterizationSpec,
    PDGainsSpec,
    PerturbedSpec,
    ProjectionSpec,
    RelativeGain,
    RobustSpec,
)
from adaptrack.schema_types import (  # noqa: F401  # noqa: F401
    GAIN_LIMIT,
    LENGTH_LIMIT,
    RATE_LIMIT,
    Flag,
    GainValue,
    Integer,
    Matrix,
    Number,
    PlainName,
    Real,
    Strict,
    Text,
    Vector,
    bounded,
    finite,
    not_bool,
)

#: Default cap on the number of logged samples (3600 s at 1 ms fits; beyond it, say so).
DEFAULT_MAX_SAMPLES = 4_000_000

__all__ = [
    "AdaptationSpec",
    "BaselineSpec",
    "BaselineType",
    "ControllerSpec",
    "ControllerType",
    "FourierOptimizeSpec",
    "GainValue",
    "GainsSpec",
    "GammaGroups",
    "InitialEstimates",
    "Matrix",
    "ModelField",
    "ModelSpec",
    "Number",
    "OutputsSpec",
    "PDGainsSpec",
    "ParameterizationSpec",
    "PayloadSpec",
    "PerturbedSpec",
    "PlantSpec",
    "ProjectionSpec",
    "Real",
    "RelativeGain",
    "RobotSpec",
    "RobustSpec",
    "Scenario",
    "SensorNoiseSpec",
    "ShapeSpec",
    "SimulationSpec",
    "SineTerm",
    "TrajectorySpec",
    "Vector",
]


class RobotSpec(Strict):
    """``robot``: which arm, and which joints to lock."""

    name: Text | None = Field(None, description="bundled or example-robot-data name")
    urdf: Text | None = Field(None, description="URDF path, relative to the scenario file")
    locked_joints: list[str] | None = Field(None, description="joints to lock (default: the arm's)")
    lock_positions: dict[str, Real] = Field(default_factory=dict, description="[rad] or [m]")
    initial_q: Vector | None = Field(None, description="initial positions [rad]; default q_d(0)")
    initial_dq: Vector | None = Field(
        None, description="initial velocities [rad/s]; default q̇_d(0) (on the desired trajectory)"
    )
    end_effector: Text | None = Field(None, description="tool frame for paths (default: the arm's)")

    _check_finite = field_validator("lock_positions", "initial_q", "initial_dq")(finite)
    _check_bounded = field_validator("lock_positions", "initial_q")(bounded(LENGTH_LIMIT))
    _check_bounded_rate = field_validator("initial_dq")(bounded(RATE_LIMIT))

    @model_validator(mode="after")
    def _one_source(self) -> RobotSpec:
        if (self.name is None) == (self.urdf is None):
            raise ValueError("give exactly one of 'name' or 'urdf'")
        return self


class ShapeSpec(Strict):
    """A primitive: exactly one of ``box`` [x, y, z], ``sphere`` r, ``cylinder`` [r, length] (m)."""

    box: Annotated[list[Annotated[Real, Field(gt=0)]], Field(min_length=3, max_length=3)] | None = None
    sphere: Annotated[Real, Field(gt=0)] | None = None
    cylinder: Annotated[list[Annotated[Real, Field(gt=0)]], Field(min_length=2, max_length=2)] | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> ShapeSpec:
        given = [k for k in ("box", "sphere", "cylinder") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of box, sphere, cylinder")
        return self


class PayloadSpec(Strict):
    """One payload: where, what, and when it is carried."""

    name: Text = "payload"
    frame: Text
    mass: Annotated[Real, Field(gt=0, description="[kg]")]
    com: Annotated[Vector, Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    inertia: Vector | Matrix | None = Field(
        None, description="about the CoM in the frame's axes [kg m^2]: 3 principal or 3x3"
    )
    shape: ShapeSpec | None = None
    attach: Annotated[Real, Field(ge=0, description="t_on [s]")] = 0.0
    detach: Real | None = Field(None, description="t_off [s]; null: stays attached")

    @model_validator(mode="after")
    def _inertia_or_shape(self) -> PayloadSpec:
        if (self.inertia is None) == (self.shape is None):
            raise ValueError("give exactly one of 'inertia' or 'shape'")
        if self.detach is not None and self.detach <= self.attach:
            raise ValueError(f"detach ({self.detach}) must be after attach ({self.attach})")
        return self

    _check_finite = field_validator("com", "inertia", "mass", "attach")(finite)
    _check_bounded = field_validator("com", "attach")(bounded(LENGTH_LIMIT))
    _check_bounded_mass = field_validator("inertia", "mass")(bounded(RATE_LIMIT))
    _check_finite_before = field_validator("mass", "attach", "detach", mode="before")(finite)


class SineTerm(Strict):
    """One sine: amplitude [rad], angular frequency [rad/s], phase [rad]."""

    amplitude: Real
    omega: Annotated[Real, Field(ge=0)]
    phase: Real = 0.0

    _check_finite = field_validator("amplitude", "omega", "phase")(finite)
    _check_bounded = field_validator("amplitude")(bounded(LENGTH_LIMIT))
    _check_bounded_rate = field_validator("omega", "phase")(bounded(RATE_LIMIT))


class FourierOptimizeSpec(Strict):
    """``trajectory.optimize``: coefficients chosen for the condition number of the base regressor."""

    harmonics: Annotated[Integer, Field(ge=1, le=20)] = 5
    seed: Annotated[Integer, Field(ge=0, le=2**63 - 1)] | None = Field(None, description="default: the scenario's seed")
    iterations: Annotated[Integer, Field(ge=1, le=100000)] = 300
    time_budget: Annotated[Real, Field(gt=0, le=3600)] = 30.0
    margin: Annotated[Real, Field(gt=0, le=1)] = 0.9
    max_velocity: Annotated[Real, Field(gt=0)] | None = None


class TrajectorySpec(Strict):
    """Desired motion: ``sines``, ``quintic``, ``setpoint`` or ``fourier``."""

    type: Literal["sines", "quintic", "setpoint", "fourier"]
    base_frequency: Annotated[Real, Field(gt=0)] | None = Field(None, description="fourier: f_f [Hz]")
    a: Matrix | None = Field(None, description="fourier: sine coefficients [rad/s], one row per joint")
    b: Matrix | None = Field(None, description="fourier: cosine coefficients [rad/s], one row per joint")
    optimize: FourierOptimizeSpec | None = Field(None, description="fourier: optimise a, b (and offsets)")
    offsets: Vector | None = Field(None, description="sines: per-joint offsets [rad]")
    sines: list[list[SineTerm]] | None = Field(None, description="sines: per joint, the terms")
    times: Vector | None = Field(None, description="quintic: waypoint times [s]")
    waypoints: Matrix | None = Field(None, description="quintic: positions, one row per time")
    position: Vector | None = Field(None, description="setpoint: position [rad]")

    @model_validator(mode="after")
    def _fields_for_type(self) -> TrajectorySpec:
        need = {
            "sines": ("sines",),
            "quintic": ("times", "waypoints"),
            "setpoint": ("position",),
            "fourier": ("base_frequency",),
        }
        for key in need[self.type]:
            if getattr(self, key) is None:
                raise ValueError(f"type '{self.type}' needs '{key}'")
        allowed = set(need[self.type]) | ({"offsets"} if self.type in ("sines", "fourier") else set())
        if self.type == "fourier":
            explicit = self.a is not None or self.b is not None
            if explicit == (self.optimize is not None):
                raise ValueError("type 'fourier' needs either both 'a' and 'b', or 'optimize'")
            if explicit and (self.a is None or self.b is None):
                raise ValueError("type 'fourier' needs both 'a' and 'b'")
            if explicit and self.offsets is None:
                raise ValueError("type 'fourier' with explicit coefficients needs 'offsets'")
            allowed |= {"a", "b", "optimize"}
        for key in ("offsets", "sines", "times", "waypoints", "position", "base_frequency", "a", "b", "optimize"):
            if key not in allowed and getattr(self, key) is not None:
                raise ValueError(f"'{key}' does not apply to type '{self.type}'")
        return self

    _check_finite = field_validator("offsets", "times", "waypoints", "position", "a", "b")(finite)
    _check_bounded = field_validator("offsets", "times", "waypoints", "position")(bounded(LENGTH_LIMIT))
    _check_bounded_rate = field_validator("a", "b", "base_frequency")(bounded(RATE_LIMIT))


class SimulationSpec(Strict):
    """Integration: step [s], duration [s], integrator, and the options of the simulation.

    Every field but those of :attr:`SCENARIO_FIELDS` is a keyword of
    :class:`~adaptrack.sim.simulation.Simulation` by its name
    (:meth:`simulation_keywords`), and the run's summary shows every field but those of
    :attr:`UNSUMMARIZED`, the :attr:`SAMPLED_FIELDS` only in the sampled mode (:meth:`summary`):
    a new option of the simulation is its field here and its keyword of ``Simulation``.
    """

    #: Read by the scenario itself: the step and length (``Simulation``'s own arguments, a
    #: refined run changes them), the integrator (RK4 only), the sample cap, the gravity (set on
    #: the robot before any model is derived).
    SCENARIO_FIELDS: ClassVar[tuple[str, ...]] = ("dt", "duration", "integrator", "max_samples", "gravity")
    #: Shown in the summary only when ``mode`` is ``sampled``, after the others.
    SAMPLED_FIELDS: ClassVar[tuple[str, ...]] = ("mode", "control_rate", "adaptation_integrator")
    #: Never shown in the summary (a cap on the run, not what it is).
    UNSUMMARIZED: ClassVar[tuple[str, ...]] = ("max_samples",)

    dt: Annotated[Real, Field(gt=0, le=0.1)] = 1e-3
    duration: Annotated[Real, Field(gt=0, le=3600)]
    integrator: Literal["rk4"] = "rk4"
    mode: Literal["continuous", "sampled"] = "continuous"
    control_rate: Annotated[Real, Field(gt=0, description="sampled: f_c [Hz]")] | None = None
    adaptation_integrator: Literal["euler", "rk4"] = "euler"
    max_samples: Annotated[Integer, Field(ge=1)] | None = Field(
        None, description=f"cap on duration/dt + 1 (default {DEFAULT_MAX_SAMPLES}); raise it explicitly for longer runs"
    )
    gravity: Annotated[list[Annotated[Real, Field(ge=-1000, le=1000)]], Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [0.0, 0.0, -9.81],
        description="[m/s^2] in the base frame: plant, every controller's model and the regressor",
    )

    _check_finite = field_validator("dt", "duration", "control_rate", "gravity", mode="before")(finite)

    @property
    def n_samples(self) -> int:
        """Number of logged samples, ``round(duration / dt) + 1`` (the loop's own count)."""
        return int(round(self.duration / self.dt)) + 1

    def simulation_keywords(self) -> dict[str, Any]:
        """The keywords of :class:`~adaptrack.sim.simulation.Simulation` of this section, by field name."""
        return {key: getattr(self, key) for key in type(self).model_fields if key not in self.SCENARIO_FIELDS}

    def summary(self) -> dict[str, Any]:
        """The section as the run's summary shows it: every run's fields, then the sampled mode's."""
        hidden = self.UNSUMMARIZED + self.SAMPLED_FIELDS
        shown = {key: getattr(self, key) for key in type(self).model_fields if key not in hidden}
        if self.mode == "sampled":
            shown.update((key, getattr(self, key)) for key in self.SAMPLED_FIELDS)
        return {key: list(value) if isinstance(value, list) else value for key, value in shown.items()}

    @model_validator(mode="after")
    def _rate_for_mode(self) -> SimulationSpec:
        if self.duration < self.dt:
            raise ValueError(f"duration ({self.duration:g} s) must be at least one step dt ({self.dt:g} s)")
        if not math.isfinite(self.duration / self.dt):
            raise ValueError(f"duration / dt is not a finite number of steps (dt = {self.dt:g} s)")
        if self.mode == "sampled" and self.control_rate is None:
            raise ValueError("mode 'sampled' needs 'control_rate' [Hz]")
        if self.mode != "sampled" and self.control_rate is not None:
            raise ValueError("'control_rate' only applies to mode 'sampled'")
        return self


class SensorNoiseSpec(Strict):
    """``plant.sensor_noise``: standard deviations of the measurement noise."""

    q: Annotated[Real, Field(ge=0, description="[rad]")] = 0.0
    dq: Annotated[Real, Field(ge=0, description="[rad/s]")] = 0.0

    _check_finite = field_validator("q", "dq", mode="before")(finite)
    _check_bounded = field_validator("q")(bounded(LENGTH_LIMIT))
    _check_bounded_rate = field_validator("dq")(bounded(RATE_LIMIT))


class PlantBase(Strict):
    """``plant``'s fields shared by every plant; :data:`PlantSpec` adds ``engine``'s choices and each plant's own."""

    saturation: Flag = Field(False, description="clip the torque at the URDF effort limits")
    sensor_noise: SensorNoiseSpec | None = None
    torque_noise: Annotated[Real, Field(ge=0, le=1, description="relative std of the applied torque")] = 0.0
    coulomb: Vector | Literal["urdf"] | None = Field(
        None, description="[N m] per joint, or 'urdf' for the URDF's <dynamics friction>; default none"
    )
    coulomb_smoothing: Annotated[Real, Field(gt=0, description="eps_p [rad/s] of tanh(q'/eps_p)")] = 0.02
    armature: Vector | None = Field(None, description="[kg m^2] per joint; default the URDF's (zero)")
    engine: str = "pinocchio"

    _check_finite = field_validator("coulomb", "armature", "torque_noise", "coulomb_smoothing", mode="before")(finite)
    _check_bounded = field_validator("coulomb", "armature", "coulomb_smoothing")(bounded(RATE_LIMIT))

    @model_validator(mode="after")
    def _fields_of_the_plant(self) -> PlantBase:
        own = _own_fields(self.engine)
        for name, entry in plant_entries().items():
            if entry.options is None or name == self.engine:
                continue
            for key in entry.options.model_fields:
                if key in self.model_fields_set and key not in own:
                    raise ValueError(f"'{key}' applies to engine '{name}' only (engine is '{self.engine}')")
        return self


def _own_fields(engine: str) -> tuple[str, ...]:
    options = plant_entries()[engine].options
    return tuple(options.model_fields) if options is not None else ()


def _plant_spec() -> type[PlantBase]:
    """``plant``: ``engine`` one of the registered plants, then each plant's own fields."""
    entries = plant_entries()
    names = tuple(entries)
    summary = "; ".join(f"{n}: {e.summary}" for n, e in entries.items())
    fields: dict[str, Any] = {
        "engine": (Literal[names], Field(names[0], description=f"who simulates the arm: {summary}")),
    }
    for entry in entries.values():
        if entry.options is not None:
            for key, info in entry.options.model_fields.items():
                if key in fields or key in PlantBase.model_fields:
                    raise TypeError(f"plant '{entry.name}' redefines the plant field '{key}'")
                fields[key] = (info.annotation, info)
    return create_model(
        "PlantSpec",
        __base__=PlantBase,
        __module__=__name__,
        __doc__="``plant``: what the true arm has beyond the URDF and payloads, and who simulates it.",
        **fields,
    )


#: ``plant``, built from the plant registry (:mod:`adaptrack.engines.plants`).
if TYPE_CHECKING:  # type checkers see the shared fields; the registry's are checked at run time
    PlantSpec = PlantBase
else:
    PlantSpec = _plant_spec()


class OutputsSpec(Strict):
    """What to write, and where (relative to the scenario file unless absolute)."""

    folder: Text | None = Field(None, description="default: out/<scenario name> in the cwd")
    plots: list[Literal[figure_names()]] = Field(  # type: ignore[valid-type]  # the figure registry's stems
        default_factory=list,
        description="PNG figures to write (default none: report.html shows them all; `run --plots` writes every one)",
    )
    report: Flag = Field(True, description="write report.html (interactive plots, tables, 3-D animation)")
    format: Literal[tuple(TABLE_FORMATS)] = Field(  # type: ignore[valid-type]  # adaptrack.io.tables's encodings
        "csv", description="trajectory and diagnostics tables"
    )
    every: Annotated[
        Integer,
        BeforeValidator(not_bool),
        Field(ge=1, le=1_000_000, description="write one sample in `every` (and the last)"),
    ] = 1
    lesson_csv: Flag = Field(False, description="also write the lesson's CSV layout (1 DOF)")
    diagnostics: Flag = Field(True, description="excitation, identifiable error, physical consistency")
    diagnostics_window: Annotated[Real, Field(gt=0, description="[s]")] = 2.0
    recovery_fraction: Annotated[
        Real,
        Field(
            gt=0,
            le=1,
            description=(
                "recovery after a payload event: |e| back within this fraction of the desired motion's amplitude "
                "(the same threshold for every controller)"
            ),
        ),
    ] = 0.05
    recovery_tolerance: (
        Annotated[
            Real, Field(gt=0, description=("[rad] an absolute recovery threshold on |e| instead of recovery_fraction"))
        ]
        | None
    ) = None


class Scenario(Strict):
    """A whole scenario file."""

    name: PlainName | None = Field(None, description="names the output folder out/<name>: no path separators")
    description: str = ""
    seed: Annotated[Integer, Field(ge=0, le=2**63 - 1, description="random seed (noise, optimizers)")] = 0
    robot: RobotSpec
    payloads: list[PayloadSpec] = []
    controller: ControllerSpec
    trajectory: TrajectorySpec
    simulation: SimulationSpec
    plant: PlantSpec = PlantSpec()
    outputs: OutputsSpec = OutputsSpec()
    compare: list[Annotated[BaselineType | BaselineSpec, Field(union_mode="left_to_right")]] = []
