r"""The controllers a scenario can name (``controller.type``, ``compare``), one entry per controller.

Each controller's own module declares its entry with :func:`register_controller`: the YAML name,
the function that builds the controller from a :class:`ControllerRequest`, and what the
scenario may give it — whether it may be a baseline (``compare``), whether it takes PD gains
(``K_p``, ``K_v``), whether it adapts (and so needs the scenario's parameterization, law and
initial estimates, resolved by the scenario layer into :class:`AdaptiveParts`). :func:`controller_entries`
imports every module of :mod:`adaptrack.control` first, so a new controller is one new module
there: the scenario schema's ``controller.type`` and ``compare`` literals are built from this
registry (:mod:`adaptrack.scenario.controller_schema`), the assembly calls the entry's builder
(:mod:`adaptrack.scenario.assemble`) and summary.json names a controller by its entry
(:func:`controller_type_of`). Nothing else names a controller.

The control layer knows nothing of scenario files: a builder is given resolved objects (models,
gains, the adaptation law), never YAML.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from adaptrack.registry import Registry

if TYPE_CHECKING:
    from adaptrack.control.base import Controller
    from adaptrack.control.computed_torque import PDGains
    from adaptrack.control.gains import Gains

__all__ = [
    "AdaptiveParts",
    "ControllerEntry",
    "ControllerRequest",
    "baseline_names",
    "controller_entries",
    "controller_entry",
    "controller_names",
    "controller_type_of",
    "register_controller",
]


@dataclass(frozen=True)
class AdaptiveParts:
    r"""What an adaptive controller is given beyond a fixed one (the scenario resolves these).

    Attributes:
        parameterization: The adapted :class:`~adaptrack.model.parameters.Parameterization`.
        law: The update law (:class:`~adaptrack.control.laws.AdaptationLaw`).
        initial_estimates: :math:`\hat\phi(0)`, shape (p,).
        robust: The robust modifications (:class:`~adaptrack.control.laws.Robust`), or ``None``.
        torque_limits: Joint torque limits [N m], shape (nv,), when ``saturation_aware``, else ``None``.
        saturation_aware: Freeze the adaptation on saturated joints.
    """

    parameterization: Any
    law: Any
    initial_estimates: Any
    robust: Any = None
    torque_limits: Any = None
    saturation_aware: bool = False


@dataclass(frozen=True)
class ControllerRequest:
    r"""What a controller's builder is given by the scenario.

    Attributes:
        models: The model the controller believes (``pin.Model``), or one per plant payload
            phase (``model: true``, the oracle): a tuple of one or more.
        gains: The scenario's :math:`\Lambda`, :math:`K_D` (:class:`~adaptrack.control.gains.Gains`).
        pd_gains: Given ``K_p``, ``K_v`` (:class:`~adaptrack.control.computed_torque.PDGains`), or
            ``None`` (the controller's default; only for entries with ``takes_pd_gains``).
        q0: The initial configuration, shape (nv,), or ``None``.
        label: The controller's name in reports and file names.
        adaptive: The resolved adaptation (entries with ``adapts``), else ``None``.
    """

    models: tuple
    gains: Gains
    pd_gains: PDGains | None = None
    q0: Any = None
    label: str = ""
    adaptive: AdaptiveParts | None = None

    @property
    def model(self) -> Any:
        """The one model, or the tuple of them when the controller follows the plant's phases."""
        return self.models if len(self.models) > 1 else self.models[0]


@dataclass(frozen=True)
class ControllerEntry:
    """One controller as a scenario names it.

    Attributes:
        name: The YAML name (``controller.type``, a ``compare`` entry), and the default label.
        build: ``build(request) -> Controller``.
        builds: The class it builds (summary.json's ``type`` of a controller of exactly that class).
        baseline: May be a ``compare`` entry.
        takes_pd_gains: Takes ``K_p``, ``K_v`` (``controller.gains``, ``compare[i].gains``).
        adapts: Needs the scenario's parameterization, law and initial estimates
            (:attr:`ControllerRequest.adaptive`); ``saturation_aware`` applies to it.
        summary: One line for docs and messages.
    """

    name: str
    build: Callable[[ControllerRequest], Controller]
    builds: type | None = None
    baseline: bool = True
    takes_pd_gains: bool = False
    adapts: bool = False
    summary: str = ""
    order: int = field(default=100, compare=False)


_CONTROLLERS: Registry[ControllerEntry] = Registry("controller", "adaptrack.control")


def register_controller(entry: ControllerEntry) -> ControllerEntry:
    """Add ``entry`` to the registry (called by the controller's module at import); returns it."""
    return _CONTROLLERS.register(entry)


def controller_entries() -> dict[str, ControllerEntry]:
    """Every registered controller by name, the default (``slotine_li``) first, then by ``order`` and name."""
    return _CONTROLLERS.entries()


def controller_names() -> tuple[str, ...]:
    """The names a scenario may give as ``controller.type``."""
    return _CONTROLLERS.names()


def baseline_names() -> tuple[str, ...]:
    """The names a scenario may give in ``compare``."""
    return tuple(name for name, entry in controller_entries().items() if entry.baseline)


def controller_entry(name: str) -> ControllerEntry:
    """The entry of controller ``name``.

    Raises:
        KeyError: For an unknown name (the schema refuses those before).
    """
    return controller_entries()[name]


def controller_type_of(controller: Any) -> str:
    """The YAML name of the entry that builds ``controller``'s exact class, else the class's name."""
    for name, entry in controller_entries().items():
        if entry.builds is type(controller):
            return name
    return type(controller).__name__
