"""The engines known to adaptrack, which of them are usable here, and the choice for a problem.

One module per engine: the reference engine (:mod:`~adaptrack.engines.reference`, built in) and
every module of this package named ``<name>_.py`` (:mod:`~adaptrack.engines.native_`,
:mod:`~adaptrack.engines.mujoco_`), which registers its
engine with :func:`register` when it is imported; the registry imports them on first use, so a
new engine is one new module. Engines are listed by their ``order``. ``engine="auto"`` takes,
among the usable engines whose plan applies, the plan of
lowest rank; the reference engine applies to everything, so ``auto`` always finds one.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

from adaptrack.engines.base import Engine, Plan, Problem
from adaptrack.engines.reference import ReferenceEngine
from adaptrack.errors import InvalidParameter
from adaptrack.registry import import_modules

__all__ = [
    "EngineStatus",
    "available_engines",
    "choose",
    "engine",
    "engine_names",
    "mark_first_loop",
    "register",
    "unregister",
]

_REGISTERED: dict[str, Engine] = {}
_DISCOVERED = False


class _Engines:
    """The registered engines by name, in ``order``, the engine modules imported on first use."""

    def _all(self) -> dict[str, Engine]:
        global _DISCOVERED
        if not _DISCOVERED:
            _DISCOVERED = True
            import_modules("adaptrack.engines", lambda name: name.endswith("_") and not name.startswith("_"))
        return dict(sorted(_REGISTERED.items(), key=lambda item: getattr(item[1], "order", 100)))

    def __getitem__(self, name: str) -> Engine:
        return self._all()[name]

    def __iter__(self):
        return iter(self._all())

    def __contains__(self, name: object) -> bool:
        return name in self._all()

    def values(self):
        return self._all().values()


_ENGINES = _Engines()


def register(item: Engine) -> Engine:
    """Add ``item`` to the registry under ``item.name`` (replacing one of that name)."""
    _REGISTERED[item.name] = item
    return item


def unregister(name: str) -> None:
    """Remove the engine ``name`` (a built-in one too); unknown names are ignored."""
    _REGISTERED.pop(name, None)


register(ReferenceEngine())


@dataclass(frozen=True)
class EngineStatus:
    """One engine as ``adaptrack engines`` shows it.

    Attributes:
        name: The engine's name.
        usable: Whether it can run on this machine now.
        reason: Why not (``None`` when usable).
        description: What it is.
    """

    name: str
    usable: bool
    reason: str | None
    description: str


def engine_names() -> tuple[str, ...]:
    """Registered engine names, in registration order."""
    return tuple(_ENGINES)


def engine(name: str) -> Engine:
    """The engine called ``name``; an error listing the names that exist."""
    try:
        return _ENGINES[name]
    except KeyError:
        raise InvalidParameter(f"engine {name!r} is not known; allowed values: auto, {', '.join(_ENGINES)}") from None


def available_engines() -> tuple[EngineStatus, ...]:
    """Every registered engine with whether it is usable here, and why not."""
    out = []
    for item in _ENGINES.values():
        reason = item.listed_reason()
        out.append(EngineStatus(item.name, reason is None, reason, item.description))
    return tuple(out)


def choose(problem: Problem, name: str = "auto") -> tuple[Engine, Plan]:
    """The engine and plan that run ``problem``: the named one, or under ``"auto"`` the best usable one.

    Raises:
        InvalidParameter: The named engine is unknown, not usable here, or does not apply
            (the message says why).
    """
    if name != "auto":
        item = engine(name)
        reason = item.unavailable()
        if reason is None:
            plan = item.plan(problem)
            if isinstance(plan, Plan):
                return item, plan
            reason = plan
        raise InvalidParameter(f"engine {name!r} cannot run this simulation: {reason}")
    # Plans first (cheap, no engine loaded), then availability in order of rank, so that an
    # engine that loses anyway is never loaded (nor built: the native engine's first use builds it).
    offers = []
    for order, item in enumerate(_ENGINES.values()):
        plan = item.plan(problem)
        if isinstance(plan, Plan):
            offers.append((plan.rank, order, item, plan))
    best: tuple[Engine, Plan] | None = None
    for _, _, item, plan in sorted(offers, key=lambda offer: offer[:2]):
        if item.unavailable() is None:
            best = (item, plan)
            break
    if best is None:  # only when the one engine that applies (e.g. mujoco) is not usable here
        reasons = "; ".join(f"{i.name}: {i.unavailable() or i.plan(problem)}" for i in _ENGINES.values())
        raise InvalidParameter(f"no engine can run this simulation ({reasons})")
    return best


_MARKED: list[bool] = []
_MARK_LOCK = threading.Lock()


def mark_first_loop() -> None:
    """After the process's first engine run: its wall-clock time into ``$ADAPTRACK_FIRST_STEP_FILE``, if set.

    One line, ``time.time()`` in seconds since the epoch, appended once per process. For a run
    of one step (``simulation.duration`` = ``dt``) that is the moment its first simulated step
    was done, so that a caller who noted ``time.time()`` just before starting the process
    (``benchmarks/bench.py``, section f) has the process's exact time to its first step,
    without the outputs written after it and the interpreter's exit.
    """
    path = os.environ.get("ADAPTRACK_FIRST_STEP_FILE")
    if not path or _MARKED:
        return
    with _MARK_LOCK:  # (simulations may end side by side: one line, from the first)
        if _MARKED:
            return
        _MARKED.append(True)
        with open(path, "a") as handle:
            handle.write(f"{time.time():.6f}\n")
