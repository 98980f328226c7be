"""The common part of adaptrack's registries: entries by name, filled by a package's own modules.

An extension point (adaptation laws, figures, plants, engines) is a package whose modules each
register what they bring when they are imported; the registry imports them on first use, so
a new entry is one new module. :class:`Registry` holds entries that carry a ``name`` (an
identifier: it is a YAML value and a file stem) and an ``order``; :func:`import_modules` is the
discovery alone, for a registry that keeps its own table (the engines').

Part of the floor: it imports nothing else of adaptrack.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["Registry", "import_modules"]

E = TypeVar("E")


def import_modules(package: str, keep: Callable[[str], bool]) -> None:
    """Import every module ``package.<name>`` for which ``keep(name)`` is true (their imports register)."""
    found = importlib.import_module(package)
    for info in pkgutil.iter_modules(found.__path__):
        if keep(info.name):
            importlib.import_module(f"{package}.{info.name}")


def _not_private_nor_registry(name: str) -> bool:
    return not name.startswith("_") and name != "registry"


class Registry(Generic[E]):
    """Entries by name, from the modules of ``package`` (imported on the first read).

    Args:
        kind: What an entry is, for messages ("law", "figure", "plant").
        package: The package whose modules register entries when imported.
        keep: Which of its modules to import (default: every one but ``registry`` and private ones).
    """

    def __init__(self, kind: str, package: str, keep: Callable[[str], bool] = _not_private_nor_registry):
        self.kind, self.package, self.keep = kind, package, keep
        self._entries: dict[str, E] = {}
        self._discovered = False

    def register(self, entry: E) -> E:
        """Add ``entry`` (replacing one of its name); its name must be an identifier. Returns it."""
        name = getattr(entry, "name")  # noqa: B009 (any entry type with a name)
        if not name.isidentifier():
            raise ValueError(f"a {self.kind}'s name must be an identifier, got {name!r}")
        self._entries[name] = entry
        return entry

    def entries(self) -> dict[str, E]:
        """Every entry by name, in ``order`` then name (the package's modules imported first)."""
        if not self._discovered:
            self._discovered = True
            import_modules(self.package, self.keep)
        return dict(sorted(self._entries.items(), key=lambda item: (getattr(item[1], "order", 100), item[0])))

    def names(self) -> tuple[str, ...]:
        """The entries' names, in order."""
        return tuple(self.entries())
