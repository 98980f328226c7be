"""The scenario schema: strict pydantic models of every section of a scenario file.

Unknown keys are rejected, booleans are never numbers, floats are finite. Loading, line
numbers and messages live in :mod:`adaptrack.scenario`; the field-by-field reference is
``docs/scenarios.md``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import BeforeValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

__all__ = [
    "AdaptationSpec",
    "BaselineSpec",
    "BaselineType",
    "CompositeSpec",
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
    "PhysicalLawSpec",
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


def _not_bool(value: Any) -> Any:
    if isinstance(value, bool):  # YAML true/false: never a number here (pydantic would take it as 1/0)
        raise ValueError(f"must be a number, got a boolean ({str(value).lower()})")
    return value


#: A real number as the schema takes it: an int or a float, never a boolean.
Real = Annotated[float, BeforeValidator(_not_bool)]
Number = Real
Vector = list[Real]
Matrix = list[list[Real]]
GainValue = Union[Real, Vector, Matrix]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


def _finite(value: Any) -> Any:
    if isinstance(value, bool):  # YAML true/false: never a number here (pydantic would take it as 1/0)
        raise ValueError(f"must be a number, got a boolean ({str(value).lower()})")
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError("must be finite")
    if isinstance(value, list):
        for item in value:
            _finite(item)
    elif isinstance(value, dict):
        for item in value.values():
            _finite(item)
    elif isinstance(value, BaseModel):
        _finite(value.model_dump())
    return value


class RobotSpec(_Strict):
    """``robot``: which arm, and which joints to lock."""

    name: str | None = Field(None, description="bundled or example-robot-data name")
    urdf: str | None = Field(None, description="URDF path, relative to the scenario file")
    locked_joints: list[str] | None = Field(None, description="joints to lock (default: the arm's)")
    lock_positions: dict[str, Real] = Field(default_factory=dict, description="[rad] or [m]")
    initial_q: Vector | None = Field(None, description="initial positions [rad]; default q_d(0)")
    initial_dq: Vector | None = Field(None, description="initial velocities [rad/s]; default 0")
    end_effector: str | None = Field(None, description="tool frame for paths (default: the arm's)")

    _check_finite = field_validator("lock_positions")(_finite)

    @model_validator(mode="after")
    def _one_source(self) -> RobotSpec:
        if (self.name is None) == (self.urdf is None):
            raise ValueError("give exactly one of 'name' or 'urdf'")
        return self


class ShapeSpec(_Strict):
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


class PayloadSpec(_Strict):
    """One payload: where, what, and when it is carried."""

    name: str = "payload"
    frame: str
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

    _check_finite = field_validator("com", "inertia", "mass", "attach")(_finite)
    _check_finite_before = field_validator("mass", "attach", "detach", mode="before")(_finite)


class RelativeGain(_Strict):
    """``K_D`` relative to the nominal inertia: ``K_D = bandwidth * M(q0)`` [rad/s]."""

    bandwidth: Annotated[Real, Field(gt=0)]
    diagonal: bool = False


class GainsSpec(_Strict):
    """Tracking gains: ``Lambda`` [1/s] and ``K_D`` [N m s/rad] (scalar, diagonal or matrix).

    ``K_p``, ``K_v``: the PD gains of ``computed_torque`` ([1/s^2], [1/s]), ``pd`` and
    ``pd_gravity`` ([N m/rad], [N m s/rad]) when it is the controller under test; default
    derived from ``Lambda`` and ``K_D`` (docs/baselines.md).
    """

    Lambda: GainValue
    K_D: GainValue | RelativeGain = Field(union_mode="left_to_right")
    K_p: GainValue | None = None
    K_v: GainValue | None = None

    _check_finite = field_validator("Lambda", "K_p", "K_v")(_finite)

    @model_validator(mode="after")
    def _both_pd(self) -> GainsSpec:
        if (self.K_p is None) != (self.K_v is None):
            raise ValueError("give both 'K_p' and 'K_v', or neither")
        return self


class PDGainsSpec(_Strict):
    """``compare[i].gains``: the PD gains of a ``computed_torque``, ``pd`` or ``pd_gravity`` baseline."""

    K_p: GainValue
    K_v: GainValue

    _check_finite = field_validator("K_p", "K_v")(_finite)


class PerturbedSpec(_Strict):
    """``model.perturbed``: each body's parameters times (1 + relative * N(0, 1)), made physical."""

    relative: Annotated[Real, Field(ge=0, le=10)]
    seed: int = 0

    _check_finite = field_validator("relative", mode="before")(_finite)


class ModelSpec(_Strict):
    """``model`` given as a mapping: exactly one of ``scaled``, ``perturbed``, ``urdf``."""

    scaled: Annotated[Real, Field(gt=0, le=100, description="every inertial parameter times this")] | None = None
    perturbed: PerturbedSpec | None = None
    urdf: str | None = Field(None, description="another URDF of the same arm, relative to the scenario")

    _check_finite = field_validator("scaled", mode="before")(_finite)

    @model_validator(mode="after")
    def _exactly_one(self) -> ModelSpec:
        given = [k for k in ("scaled", "perturbed", "urdf") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of scaled, perturbed, urdf (or the word nominal or true)")
        return self


def _model_word(value: Any) -> Any:
    if value is True:  # YAML reads a bare `true` as a boolean: the true plant (the oracle)
        return "true"
    if value is False:
        raise ValueError("got false; allowed values: 'nominal', 'true', {scaled: f}, {perturbed: {relative: r, seed: k}}, {urdf: PATH}")
    return value


#: The controller's model: ``nominal``, ``true``, or a :class:`ModelSpec` mapping.
ModelField = Annotated[Union[Literal["nominal", "true"], ModelSpec], BeforeValidator(_model_word)]

#: Controller types (``fixed_model`` is Slotine–Li frozen; ``computed_torque`` inverse dynamics).
ControllerType = Literal["slotine_li", "fixed_model", "computed_torque", "pd_gravity", "pd"]
BaselineType = Literal["fixed_model", "computed_torque", "pd_gravity", "pd"]


class BaselineSpec(_Strict):
    """One ``compare`` entry written as a mapping."""

    type: BaselineType
    name: str | None = Field(None, description="label (default: the type); names the CSV")
    model: ModelField = "nominal"
    gains: PDGainsSpec | None = None

    @model_validator(mode="after")
    def _gains_for_type(self) -> BaselineSpec:
        if self.gains is not None and self.type == "fixed_model":
            raise ValueError("'gains' (K_p, K_v) do not apply to 'fixed_model' (it uses controller.gains Lambda, K_D)")
        return self


class ParameterizationSpec(_Strict):
    """Which parameters are adapted."""

    kind: Literal["full", "payload_only", "subset", "lumped", "base"] = "full"
    friction: bool = Field(True, description="full/base: also adapt the per-joint (friction) columns")
    coulomb: bool = Field(False, description="add a Coulomb column <joint>.coulomb per joint")
    armature: bool = Field(False, description="add an armature column <joint>.armature per joint")
    coulomb_smoothing: Annotated[Real, Field(gt=0, description="eps [rad/s] of tanh(q'/eps)")] = 0.02
    body: str | None = Field(None, description="payload_only: the link (default: first payload's)")
    parameters: list[str] | None = Field(None, description="subset: the adapted names")
    combinations: dict[str, dict[str, Real]] | None = Field(
        None, description="lumped: name -> {full parameter: coefficient}"
    )

    @model_validator(mode="after")
    def _fields_for_kind(self) -> ParameterizationSpec:
        if self.kind == "subset" and not self.parameters:
            raise ValueError("kind 'subset' needs 'parameters'")
        if self.kind == "lumped" and not self.combinations:
            raise ValueError("kind 'lumped' needs 'combinations'")
        if self.kind != "subset" and self.parameters is not None:
            raise ValueError(f"'parameters' only applies to kind 'subset', not '{self.kind}'")
        if self.kind != "lumped" and self.combinations is not None:
            raise ValueError(f"'combinations' only applies to kind 'lumped', not '{self.kind}'")
        if self.kind != "payload_only" and self.body is not None:
            raise ValueError(f"'body' only applies to kind 'payload_only', not '{self.kind}'")
        return self


class GammaGroups(_Strict):
    """Γ per group of parameters (diagonal)."""

    mass: Annotated[Real, Field(gt=0)] | None = None
    first_moment: Annotated[Real, Field(gt=0)] | None = None
    inertia: Annotated[Real, Field(gt=0)] | None = None
    viscous: Annotated[Real, Field(gt=0)] | None = None
    default: Annotated[Real, Field(gt=0)] | None = None


class CompositeSpec(_Strict):
    """``adaptation.composite``: options of the composite law (Slotine & Li 1989)."""

    filter_bandwidth: Annotated[Real, Field(gt=0, description="lambda_f [rad/s] of the torque filter")] = 10.0
    weight: Annotated[Real, Field(gt=0)] | list[Annotated[Real, Field(gt=0)]] = Field(
        1.0, description="R: prediction-error weight, scalar or one per joint"
    )
    forgetting: Annotated[Real, Field(ge=0, description="lambda_0 [1/s]; 0: pure least squares")] = 0.0
    gain_bound: Annotated[Real, Field(gt=0, description="k0: bound on ||P||_F (needed with forgetting)")] | None = None

    _check_finite = field_validator("filter_bandwidth", "weight", "forgetting", "gain_bound", mode="before")(_finite)

    @model_validator(mode="after")
    def _bound_with_forgetting(self) -> CompositeSpec:
        if self.forgetting > 0 and self.gain_bound is None:
            raise ValueError("'forgetting' > 0 needs 'gain_bound' (k0, the bound on ||P||_F)")
        return self


class PhysicalLawSpec(_Strict):
    """``adaptation.physically_consistent``: options of the log-det natural-gradient law."""

    viscous_gamma: Annotated[Real, Field(gt=0, description="gain of the viscous coefficients")] = 0.1
    viscous_rule: Literal["log", "gradient"] = "log"

    _check_finite = field_validator("viscous_gamma", mode="before")(_finite)


class ProjectionSpec(_Strict):
    """``adaptation.robust.projection``: per-parameter bounds and/or the physical set."""

    bounds: dict[str, Annotated[list[Real], Field(min_length=2, max_length=2)]] = Field(
        default_factory=dict, description="adapted name -> [lower, upper] (null-free; use -.inf/.inf)"
    )
    physical_floor: Annotated[Real, Field(ge=0)] | None = Field(
        None, description="keep lambda_min(pseudo-inertia) >= this for every adapted body"
    )
    physical_layer: Annotated[Real, Field(gt=0)] | None = Field(
        None, description="boundary layer above the floor where the projection phases in (default: the floor)"
    )

    @model_validator(mode="after")
    def _something(self) -> ProjectionSpec:
        if not self.bounds and self.physical_floor is None:
            raise ValueError("give 'bounds' and/or 'physical_floor'")
        if self.physical_layer is not None and self.physical_floor is None:
            raise ValueError("'physical_layer' needs 'physical_floor'")
        for name, (lo, hi) in self.bounds.items():
            if not lo < hi:
                raise ValueError(f"bounds of '{name}': lower ({lo}) must be below upper ({hi})")
        return self


class RobustSpec(_Strict):
    """``adaptation.robust``: modifications usable with every law."""

    projection: ProjectionSpec | None = None
    sigma: Annotated[Real, Field(ge=0, description="sigma-modification leak [1/s]")] = 0.0
    deadzone: Annotated[Real, Field(ge=0, description="dead-zone radius on ||s|| [rad/s]")] = 0.0

    _check_finite = field_validator("sigma", "deadzone", mode="before")(_finite)


class AdaptationSpec(_Strict):
    """The update law, its gain Γ and options."""

    law: Literal["gradient", "composite", "physically_consistent"] = "gradient"
    gamma: Real | Vector | Matrix | GammaGroups | dict[str, Annotated[Real, Field(gt=0)]] = Field(
        1.0,
        description="scalar, list per parameter, matrix, groups, or by parameter name",
        union_mode="left_to_right",
    )
    composite: CompositeSpec | None = None
    physically_consistent: PhysicalLawSpec | None = None
    robust: RobustSpec | None = None

    _check_finite = field_validator("gamma", mode="before")(_finite)

    @model_validator(mode="after")
    def _options_for_law(self) -> AdaptationSpec:
        for key in ("composite", "physically_consistent"):
            if getattr(self, key) is not None and self.law != key:
                raise ValueError(f"'{key}' options only apply to law '{key}', not '{self.law}'")
        return self


class InitialEstimates(_Strict):
    """``initial_estimates``: the nominal model by default, scaled, or explicit values."""

    source: Literal["nominal"] = "nominal"
    scale: Annotated[Real, Field(gt=0)] = 1.0
    values: dict[str, Real] = Field(default_factory=dict)

    _check_finite = field_validator("scale", "values", mode="before")(_finite)


class ControllerSpec(_Strict):
    """The controller under test."""

    type: ControllerType = "slotine_li"
    gains: GainsSpec
    model: ModelField = Field("nominal", description="the model the controller believes (initial estimates of slotine_li)")
    parameterization: ParameterizationSpec = ParameterizationSpec()
    adaptation: AdaptationSpec = AdaptationSpec()
    initial_estimates: InitialEstimates = InitialEstimates()
    saturation_aware: bool = Field(
        False, description="slotine_li: freeze adaptation on joints at their URDF effort limit"
    )


class SineTerm(_Strict):
    """One sine: amplitude [rad], angular frequency [rad/s], phase [rad]."""

    amplitude: Real
    omega: Annotated[Real, Field(ge=0)]
    phase: Real = 0.0


class FourierOptimizeSpec(_Strict):
    """``trajectory.optimize``: coefficients chosen for the condition number of the base regressor."""

    harmonics: Annotated[int, Field(ge=1, le=20)] = 5
    seed: int | None = Field(None, description="default: the scenario's seed")
    iterations: Annotated[int, Field(ge=1, le=100000)] = 300
    time_budget: Annotated[Real, Field(gt=0, le=3600)] = 30.0
    margin: Annotated[Real, Field(gt=0, le=1)] = 0.9
    max_velocity: Annotated[Real, Field(gt=0)] | None = None


class TrajectorySpec(_Strict):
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
        need = {"sines": ("sines",), "quintic": ("times", "waypoints"), "setpoint": ("position",),
                "fourier": ("base_frequency",)}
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

    _check_finite = field_validator("offsets", "times", "waypoints", "position", "a", "b")(_finite)


class SimulationSpec(_Strict):
    """Integration: step [s], duration [s], integrator."""

    dt: Annotated[Real, Field(gt=0, le=0.1)] = 1e-3
    duration: Annotated[Real, Field(gt=0, le=3600)]
    integrator: Literal["rk4"] = "rk4"
    mode: Literal["continuous", "sampled"] = "continuous"
    control_rate: Annotated[Real, Field(gt=0, description="sampled: f_c [Hz]")] | None = None
    adaptation_integrator: Literal["euler", "rk4"] = "euler"
    gravity: Annotated[list[Annotated[Real, Field(ge=-1000, le=1000)]], Field(min_length=3, max_length=3)] = Field(
        default_factory=lambda: [0.0, 0.0, -9.81],
        description="[m/s^2] in the base frame: plant, every controller's model and the regressor",
    )

    _check_finite = field_validator("dt", "duration", "control_rate", "gravity", mode="before")(_finite)

    @model_validator(mode="after")
    def _rate_for_mode(self) -> SimulationSpec:
        if self.mode == "sampled" and self.control_rate is None:
            raise ValueError("mode 'sampled' needs 'control_rate' [Hz]")
        if self.mode != "sampled" and self.control_rate is not None:
            raise ValueError("'control_rate' only applies to mode 'sampled'")
        return self


class SensorNoiseSpec(_Strict):
    """``plant.sensor_noise``: standard deviations of the measurement noise."""

    q: Annotated[Real, Field(ge=0, description="[rad]")] = 0.0
    dq: Annotated[Real, Field(ge=0, description="[rad/s]")] = 0.0


class PlantSpec(_Strict):
    """``plant``: what the true arm has beyond the URDF and payloads."""

    saturation: bool = Field(False, description="clip the torque at the URDF effort limits")
    sensor_noise: SensorNoiseSpec | None = None
    torque_noise: Annotated[Real, Field(ge=0, le=1, description="relative std of the applied torque")] = 0.0
    coulomb: Vector | Literal["urdf"] | None = Field(
        None, description="[N m] per joint, or 'urdf' for the URDF's <dynamics friction>; default none"
    )
    coulomb_smoothing: Annotated[Real, Field(gt=0, description="eps_p [rad/s] of tanh(q'/eps_p)")] = 0.02
    armature: Vector | None = Field(None, description="[kg m^2] per joint; default the URDF's (zero)")
    engine: Literal["pinocchio", "mujoco"] = Field(
        "pinocchio", description="who simulates the arm: Pinocchio's ABA with RK4, or MuJoCo"
    )
    integrator: Literal["implicitfast", "rk4", "euler"] | None = Field(
        None, description="mujoco: MuJoCo's integrator (default implicitfast)"
    )
    timestep: Annotated[Real, Field(gt=0, le=0.1, description="mujoco: MuJoCo's step [s] (default simulation.dt)")] | None = None
    damping: Vector | None = Field(None, description="mujoco: joint damping [N m s/rad] per joint (default the URDF's)")
    frictionloss: Vector | None = Field(None, description="mujoco: dry joint friction [N m] per joint (default none)")
    ctrlrange: bool | None = Field(None, description="mujoco: clip the motors at the URDF effort limits (default true)")
    contacts: bool | None = Field(None, description="mujoco: keep MuJoCo's contact solver on (default false)")

    _check_finite = field_validator(
        "coulomb", "armature", "torque_noise", "coulomb_smoothing", "timestep", "damping", "frictionloss", mode="before"
    )(_finite)

    @model_validator(mode="after")
    def _mujoco_fields(self) -> PlantSpec:
        if self.engine != "mujoco":
            for name in ("integrator", "timestep", "damping", "frictionloss", "ctrlrange", "contacts"):
                if getattr(self, name) is not None:
                    raise ValueError(f"'{name}' applies to engine 'mujoco' only (engine is '{self.engine}')")
        elif self.coulomb is not None and self.frictionloss is not None:
            raise ValueError("give 'frictionloss' or 'coulomb' (MuJoCo's frictionloss then), not both")
        return self


class OutputsSpec(_Strict):
    """What to write, and where (relative to the scenario file unless absolute)."""

    folder: str | None = Field(None, description="default: out/<scenario name> in the cwd")
    plots: list[Literal["tracking", "error", "lyapunov", "torque", "cartesian", "estimates", "identification"]] = [
        "tracking",
        "error",
        "lyapunov",
        "torque",
        "cartesian",
        "estimates",
        "identification",
    ]
    report: bool = Field(True, description="write report.html (interactive plots, tables, 3-D animation)")
    format: Literal["csv", "parquet"] = Field("csv", description="trajectory and diagnostics tables")
    every: Annotated[int, BeforeValidator(_not_bool),
                     Field(ge=1, le=1_000_000, description="write one sample in `every` (and the last)")] = 1
    lesson_csv: bool = Field(False, description="also write the lesson's CSV layout (1 DOF)")
    diagnostics: bool = Field(True, description="excitation, identifiable error, physical consistency")
    diagnostics_window: Annotated[Real, Field(gt=0, description="[s]")] = 2.0


class Scenario(_Strict):
    """A whole scenario file."""

    name: str | None = None
    description: str = ""
    seed: int = 0
    robot: RobotSpec
    payloads: list[PayloadSpec] = []
    controller: ControllerSpec
    trajectory: TrajectorySpec
    simulation: SimulationSpec
    plant: PlantSpec = PlantSpec()
    outputs: OutputsSpec = OutputsSpec()
    compare: list[Annotated[Union[BaselineType, BaselineSpec], Field(union_mode="left_to_right")]] = []
