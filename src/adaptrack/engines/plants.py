"""The plants a scenario can name (``plant.engine``), one entry per plant, declared by its own module.

A *plant* is what integrates the true arm. The built-in one is Pinocchio's (the payload
schedule's models, ABA, RK4 by the engines: :mod:`adaptrack.engines.plant`); any other is a
*plant model* handed to :class:`~adaptrack.sim.simulation.Simulation` as ``plant=`` — an
object with:

* ``engine``: the name of the engine that steps it (:mod:`adaptrack.engines.registry`);
* ``label``: a few words for messages ("MuJoCo's");
* ``bind(sim)`` → the model checked against the simulation and the plant the engine steps
  (``(model, built)``, e.g. :class:`~adaptrack.engines.mujoco_plant.MujocoSettings` and its
  :class:`~adaptrack.engines.mujoco_plant.MujocoPlant`);
* ``summary(sim)`` → the ``engine`` block of ``summary.json``.

Every other engine refuses a problem that carries a plant model (another plant, not another
integrator), so nothing above the engines names a plant.

The scenario side is this registry: a :class:`PlantEntry` gives the YAML name, the model of the
plant's own options (flat fields of the ``plant`` section, refused for other plants) and a
builder from a :class:`PlantRequest` to :class:`~adaptrack.sim.simulation.Simulation` keywords.
:func:`plant_entries` imports the engine modules (``engines/<name>_.py``) first, so a new plant
is one such module (its plant model, its engine and its entry).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel

from adaptrack.errors import InvalidParameter
from adaptrack.registry import Registry

__all__ = [
    "PlantEntry",
    "PlantOptionError",
    "PlantRequest",
    "plant_entries",
    "plant_entry",
    "plant_names",
    "register_plant",
]


class PlantOptionError(InvalidParameter):
    """A bad plant option, located by its field in the scenario (e.g. ``"plant.timestep"``)."""

    def __init__(self, field_name: str, message: str):
        super().__init__(message)
        self.field_name = field_name


@dataclass(frozen=True)
class PlantRequest:
    """What a plant's builder is given by the scenario.

    Attributes:
        robot: The nominal :class:`~adaptrack.model.robots.Robot`.
        plant: The validated ``plant`` section (its shared fields: saturation, coulomb, armature...).
        options: The plant's own options (an instance of its entry's ``options`` model), or ``None``.
        simulation: The validated ``simulation`` section (dt, mode, control_rate).
        keywords: The :class:`~adaptrack.sim.simulation.Simulation` keywords resolved so far
            (mode, control_rate, saturation, coulomb, armature, noise...).
    """

    robot: Any
    plant: Any
    options: Any
    simulation: Any
    keywords: dict


@dataclass(frozen=True)
class PlantEntry:
    """One plant as a scenario names it.

    Attributes:
        name: The YAML name (``plant.engine``).
        build: ``build(request) -> dict`` of :class:`~adaptrack.sim.simulation.Simulation` keywords
            that replace the resolved ones (``plant=`` its plant model, and e.g. ``mode``);
            raises :class:`PlantOptionError` for a bad value.
        options: The pydantic model of the plant's own fields in the ``plant`` section, or ``None``.
        summary: One line for docs and messages.
        defaults: ``defaults(scenario) -> {option: value}``: what each of its options resolves to
            when the scenario leaves it out (``scenario``: the scenario's ``model_dump``), for
            ``adaptrack show``; ``None`` (an unset option shows nothing, as a field that does not apply).
    """

    name: str
    build: Callable[[PlantRequest], dict]
    options: type[BaseModel] | None = None
    summary: str = ""
    defaults: Callable[[dict], dict] | None = None
    order: int = field(default=100, compare=False)


#: (engines/<name>_.py modules: each registers its plant, if it brings one)
_PLANTS: Registry[PlantEntry] = Registry(
    "plant", "adaptrack.engines", keep=lambda name: name.endswith("_") and not name.startswith("_")
)


def register_plant(entry: PlantEntry) -> PlantEntry:
    """Add ``entry`` to the registry (called by the plant's module at import); returns it."""
    return _PLANTS.register(entry)


def plant_entries() -> dict[str, PlantEntry]:
    """Every registered plant by name, the default (``pinocchio``) first."""
    return _PLANTS.entries()


def plant_names() -> tuple[str, ...]:
    """The names a scenario may give as ``plant.engine``."""
    return _PLANTS.names()


def plant_entry(name: str) -> PlantEntry:
    """The entry of plant ``name`` (``KeyError`` for an unknown one; the schema refuses those)."""
    return plant_entries()[name]


register_plant(
    PlantEntry(
        "pinocchio",
        lambda request: {},
        order=0,
        summary="Pinocchio's ABA on the URDF and its payloads, integrated with RK4 by the engines",
    )
)
