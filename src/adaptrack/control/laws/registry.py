r"""The adaptation laws a scenario can name (``controller.adaptation.law``), one entry per law.

Each law's own module declares its entry with :func:`register_law`: the YAML name, the model of
its options (the ``controller.adaptation.<name>:`` mapping; ``None`` for a law without options)
and the function that builds the law from a :class:`LawRequest`. :func:`law_entries` imports
every module of :mod:`adaptrack.control.laws` first, so a new law is one new module there: the
scenario schema's ``law`` literal and its option fields are built from this registry
(:mod:`adaptrack.scenario.controller_schema`), and the assembly calls the entry's builder
(:mod:`adaptrack.scenario.assemble`). Nothing else names a law.

A builder raises :class:`LawOptionError` for a bad value, naming the field below
``controller.adaptation`` (``"gamma"``, ``"composite.weight"``), or
:class:`~adaptrack.errors.InvalidParameter` (located at ``controller.adaptation``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel

from adaptrack.errors import InvalidParameter
from adaptrack.registry import Registry

__all__ = ["LawEntry", "LawOptionError", "LawRequest", "law_entries", "law_entry", "law_names", "register_law"]


class LawOptionError(InvalidParameter):
    """A bad law option, located by its field below ``controller.adaptation`` (e.g. ``"gamma"``)."""

    def __init__(self, field_name: str, message: str, *, absolute: bool = False):
        super().__init__(message)
        self.field_name = field_name
        self.absolute = absolute  # field_name is a whole dotted path (e.g. "controller.parameterization")


@dataclass(frozen=True)
class LawRequest:
    r"""What a law's builder is given by the scenario.

    Attributes:
        model: The Pinocchio model the controller believes at t = 0 (``pin.Model``).
        parameterization: The adapted :class:`~adaptrack.model.parameters.Parameterization`.
        gamma: The YAML value of ``adaptation.gamma`` as validated (scalar, list, matrix, groups,
            or a mapping by adapted parameter name).
        resolved_gamma: ``resolved_gamma()`` is :math:`\Gamma` per adapted parameter, shape (p,)
            or (p, p), every YAML form resolved (raises a located error).
        options: The law's validated options (an instance of its entry's ``options`` model, the
            defaults when the scenario gives none), or ``None`` for a law without options.
    """

    model: Any
    parameterization: Any
    gamma: Any
    resolved_gamma: Callable[[], Any]
    options: Any = None


@dataclass(frozen=True)
class LawEntry:
    """One adaptation law as a scenario names it.

    Attributes:
        name: The YAML name (``controller.adaptation.law``), also the options' key.
        build: ``build(request) -> AdaptationLaw``.
        options: The pydantic model of its options, or ``None``.
        summary: One line for ``docs`` and messages.
    """

    name: str
    build: Callable[[LawRequest], Any]
    options: type[BaseModel] | None = None
    summary: str = ""
    order: int = field(default=100, compare=False)


_LAWS: Registry[LawEntry] = Registry("law", "adaptrack.control.laws")


def register_law(entry: LawEntry) -> LawEntry:
    """Add ``entry`` to the registry (called by the law's module at import); returns it."""
    return _LAWS.register(entry)


def law_entries() -> dict[str, LawEntry]:
    """Every registered law by name, the default (``gradient``) first, then by ``order`` and name."""
    return _LAWS.entries()


def law_names() -> tuple[str, ...]:
    """The names a scenario may give as ``controller.adaptation.law``."""
    return _LAWS.names()


def law_entry(name: str) -> LawEntry:
    """The entry of law ``name``.

    Raises:
        KeyError: For an unknown name (the schema refuses those before).
    """
    return law_entries()[name]
