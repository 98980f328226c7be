"""The scenario schema's ``controller`` and ``compare`` sections: gains, models, parameterization, laws."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BeforeValidator, Field, create_model, field_validator, model_serializer, model_validator

from adaptrack.control.laws.registry import law_entries
from adaptrack.control.registry import baseline_names, controller_entries, controller_entry, controller_names
from adaptrack.schema_types import (
    GAIN_LIMIT,
    RATE_LIMIT,
    Flag,
    GainValue,
    Integer,
    Matrix,
    PlainName,
    Real,
    Strict,
    Text,
    Vector,
    bounded,
    finite,
)

__all__ = [
    "AdaptationSpec",
    "BaselineSpec",
    "BaselineType",
    "ControllerSpec",
    "ControllerType",
    "GainsSpec",
    "GammaGroups",
    "InitialEstimates",
    "ModelField",
    "ModelSpec",
    "PDGainsSpec",
    "ParameterizationSpec",
    "PerturbedSpec",
    "ProjectionSpec",
    "RelativeGain",
    "RobustSpec",
]


class RelativeGain(Strict):
    """``K_D`` relative to the nominal inertia: ``K_D = bandwidth * M(q0)`` [rad/s]."""

    bandwidth: Annotated[Real, Field(gt=0)]

    _check_bounded = field_validator("bandwidth")(bounded(RATE_LIMIT))
    diagonal: Flag = False


class GainsSpec(Strict):
    """Tracking gains: ``Lambda`` [1/s] and ``K_D`` [N m s/rad] (scalar, diagonal or matrix).

    ``K_p``, ``K_v``: the PD gains of ``computed_torque`` ([1/s^2], [1/s]), ``pd`` and
    ``pd_gravity`` ([N m/rad], [N m s/rad]) when it is the controller under test; default
    derived from ``Lambda`` and ``K_D`` (docs/baselines.md).
    """

    Lambda: GainValue
    K_D: GainValue | RelativeGain = Field(union_mode="left_to_right")
    K_p: GainValue | None = None
    K_v: GainValue | None = None

    _check_finite = field_validator("Lambda", "K_p", "K_v")(finite)
    _check_bounded = field_validator("Lambda")(bounded(RATE_LIMIT))
    _check_bounded_gains = field_validator("K_D", "K_p", "K_v")(bounded(GAIN_LIMIT))

    @model_validator(mode="after")
    def _both_pd(self) -> GainsSpec:
        if (self.K_p is None) != (self.K_v is None):
            raise ValueError("give both 'K_p' and 'K_v', or neither")
        return self


class PDGainsSpec(Strict):
    """``compare[i].gains``: the PD gains of a ``computed_torque``, ``pd`` or ``pd_gravity`` baseline."""

    K_p: GainValue
    K_v: GainValue

    _check_finite = field_validator("K_p", "K_v")(finite)
    _check_bounded = field_validator("K_p", "K_v")(bounded(GAIN_LIMIT))


class PerturbedSpec(Strict):
    """``model.perturbed``: each body's parameters times (1 + relative * N(0, 1)), made physical."""

    relative: Annotated[Real, Field(ge=0, le=10)]
    seed: Annotated[Integer, Field(ge=0, le=2**63 - 1)] = 0

    _check_finite = field_validator("relative", mode="before")(finite)


class ModelSpec(Strict):
    """``model`` given as a mapping: exactly one of ``scaled``, ``perturbed``, ``urdf``, ``identified``."""

    scaled: Annotated[Real, Field(gt=0, le=100, description="every inertial parameter times this")] | None = None
    perturbed: PerturbedSpec | None = None
    urdf: Text | None = Field(None, description="another URDF of the same arm, relative to the scenario")
    identified: Text | None = Field(
        None, description="an identification.json of `adaptrack identify`, relative to the scenario"
    )

    _check_finite = field_validator("scaled", mode="before")(finite)

    @model_validator(mode="after")
    def _exactly_one(self) -> ModelSpec:
        given = [k for k in ("scaled", "perturbed", "urdf", "identified") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of scaled, perturbed, urdf, identified (or the word nominal or true)")
        return self


#: Every form a ``model:`` entry may take (the error of a value that is none of them lists them).
MODEL_FORMS = (
    "'nominal', 'true', {scaled: f}, {perturbed: {relative: r, seed: k}}, {urdf: PATH}, "
    "{identified: identification.json}"
)


def _model_word(value: Any) -> Any:
    if value is True:  # YAML reads a bare `true` as a boolean: the true plant (the oracle)
        return "true"
    if value is False:
        raise ValueError(f"got false; allowed values: {MODEL_FORMS}")
    return value


#: The controller's model: ``nominal``, ``true``, or a :class:`ModelSpec` mapping.
ModelField = Annotated[Literal["nominal", "true"] | ModelSpec, BeforeValidator(_model_word)]

#: Controller types (``controller.type``) and baselines (``compare``): the registry's names
#: (:mod:`adaptrack.control.registry`), built at import.
if TYPE_CHECKING:  # type checkers see a name; the registry's are checked at run time
    ControllerType = str
    BaselineType = str
else:
    ControllerType = Literal[controller_names()]
    BaselineType = Literal[baseline_names()]


class BaselineSpec(Strict):
    """One ``compare`` entry written as a mapping."""

    type: BaselineType
    name: PlainName | None = Field(None, description="label (default: the type); names the CSV")
    model: ModelField = "nominal"
    gains: PDGainsSpec | None = None

    @model_validator(mode="after")
    def _gains_for_type(self) -> BaselineSpec:
        if self.gains is not None and not controller_entry(self.type).takes_pd_gains:
            raise ValueError(f"'gains' (K_p, K_v) do not apply to '{self.type}' (it uses controller.gains Lambda, K_D)")
        return self


#: The magnitudes a lumped combination's coefficient may have (besides 0).
LUMPED_COEFFICIENT_RANGE = (1e-6, 1e6)


class ParameterizationSpec(Strict):
    """Which parameters are adapted."""

    kind: Literal["full", "payload_only", "subset", "lumped", "base"] = "full"
    friction: Flag = Field(True, description="full/base: also adapt the per-joint (friction) columns")
    coulomb: Flag = Field(False, description="add a Coulomb column <joint>.coulomb per joint")
    armature: Flag = Field(False, description="add an armature column <joint>.armature per joint")
    coulomb_smoothing: Annotated[Real, Field(gt=0, description="eps [rad/s] of tanh(q'/eps)")] = 0.02
    body: Text | None = Field(None, description="payload_only: the link (default: first payload's)")
    parameters: list[str] | None = Field(None, description="subset: the adapted names")
    combinations: dict[str, dict[str, Real]] | None = Field(
        None, description="lumped: name -> {full parameter: coefficient}"
    )

    @field_validator("combinations")
    @classmethod
    def _combination_names_and_coefficients(cls, value):
        """Names become CSV columns (``<name>_hat``): not empty; coefficients 0 or in [1e-6, 1e6]."""
        for name, terms in (value or {}).items():
            if not name.strip():
                raise ValueError("a combination's name must not be empty (it names the <name>_hat column)")
            for parameter, coefficient in terms.items():
                finite(coefficient)
                low, high = LUMPED_COEFFICIENT_RANGE
                if coefficient != 0 and not low <= abs(coefficient) <= high:
                    raise ValueError(
                        f"{name}.{parameter}: coefficient {coefficient:g} is outside "
                        f"{low:g} <= |c| <= {high:g} (or 0): its inverse overflows the estimates"
                    )
        return value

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


class GammaGroups(Strict):
    """Γ per group of parameters (diagonal)."""

    mass: Annotated[Real, Field(gt=0)] | None = None
    first_moment: Annotated[Real, Field(gt=0)] | None = None
    inertia: Annotated[Real, Field(gt=0)] | None = None
    viscous: Annotated[Real, Field(gt=0)] | None = None
    default: Annotated[Real, Field(gt=0)] | None = None


class ProjectionSpec(Strict):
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


class RobustSpec(Strict):
    """``adaptation.robust``: modifications usable with every law."""

    projection: ProjectionSpec | None = None
    sigma: Annotated[Real, Field(ge=0, description="sigma-modification leak [1/s]")] = 0.0
    deadzone: Annotated[Real, Field(ge=0, description="dead-zone radius on ||s|| [rad/s]")] = 0.0

    _check_finite = field_validator("sigma", "deadzone", mode="before")(finite)


class AdaptationBase(Strict):
    """``controller.adaptation``'s fields shared by every law; :data:`AdaptationSpec` adds the registry's."""

    law: str = "gradient"
    gamma: Real | Vector | Matrix | GammaGroups | dict[str, Annotated[Real, Field(gt=0)]] = Field(
        1.0,
        description="scalar, list per parameter, matrix, groups, or by parameter name",
        union_mode="left_to_right",
    )
    robust: RobustSpec | None = None

    _check_finite = field_validator("gamma", mode="before")(finite)

    @model_validator(mode="after")
    def _options_for_law(self) -> AdaptationBase:
        for key, entry in law_entries().items():
            if entry.options is not None and getattr(self, key, None) is not None and self.law != key:
                raise ValueError(f"'{key}' options only apply to law '{key}', not '{self.law}'")
        return self


def _adaptation_spec() -> type[AdaptationBase]:
    """``controller.adaptation``: ``law`` one of the registered laws, then one options field per law."""
    entries = law_entries()
    names = tuple(entries)
    fields: dict[str, Any] = {"law": (Literal[names], names[0])}
    for name, entry in entries.items():
        if entry.options is not None:
            fields[name] = (entry.options | None, Field(None, description=f"options of law '{name}'"))
    return create_model(
        "AdaptationSpec",
        __base__=AdaptationBase,
        __module__=__name__,
        __doc__="The update law (one of adaptrack.control.laws.registry's), its gain Γ and options.",
        **fields,
    )


#: ``controller.adaptation``, built from the law registry (:mod:`adaptrack.control.laws.registry`).
if TYPE_CHECKING:  # type checkers see the shared fields; the registry's are checked at run time
    AdaptationSpec = AdaptationBase
else:
    AdaptationSpec = _adaptation_spec()


class InitialEstimates(Strict):
    """``initial_estimates``: the nominal model by default, scaled, or explicit values.

    ``from``: an identification.json (``adaptrack identify``) whose identified model gives the
    estimates instead of the controller's model (``scale`` and ``values`` still apply on top).
    """

    source: Literal["nominal"] = "nominal"
    scale: Annotated[Real, Field(gt=0)] = 1.0
    values: dict[str, Real] = Field(default_factory=dict)
    from_: Text | None = Field(None, alias="from", description="an identification.json, relative to the scenario")

    @model_serializer(mode="wrap")
    def _written_as_from(self, handler):
        data = handler(self)  # `show` prints the key as a scenario writes it
        if isinstance(data, dict) and "from_" in data:
            data["from"] = data.pop("from_")
        return data

    _check_finite = field_validator("scale", "values", mode="before")(finite)


class ControllerSpec(Strict):
    """The controller under test."""

    type: ControllerType = controller_names()[0]  # the registry's first: slotine_li
    gains: GainsSpec
    model: ModelField = Field(
        "nominal", description="the model the controller believes (initial estimates of slotine_li)"
    )
    parameterization: ParameterizationSpec = ParameterizationSpec()
    adaptation: AdaptationSpec = AdaptationSpec()
    initial_estimates: InitialEstimates = InitialEstimates()
    saturation_aware: Flag = Field(
        False, description="slotine_li: freeze adaptation on joints at their URDF effort limit"
    )

    @model_validator(mode="after")
    def _options_for_type(self) -> ControllerSpec:
        if self.saturation_aware and not controller_entry(self.type).adapts:
            adaptive = " or ".join(f"'{name}'" for name, entry in controller_entries().items() if entry.adapts)
            raise ValueError(f"'saturation_aware' only applies to type {adaptive}, not '{self.type}'")
        return self
