r"""The exported controller's data file: every number the C++ library reads at ``create``.

A plain text file (``controller.dat``), one entry per line, ``#`` comments::

    key value value ...

Numbers are written with Python's ``repr`` (the shortest decimal that reads back to the same
double; ``strtod`` reads it back exactly), so the library holds the very numbers of the Python
objects. Sections ``begin model NAME`` / ``begin controller NAME`` ... ``end`` group the
entries of one Pinocchio model and of one controller; docs/deploy.md lists every key.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

__all__ = ["DataWriter", "FORMAT"]

#: The first line of every data file (the C++ reader refuses another).
FORMAT = "adaptrack-controller 1"


def _number(value) -> str:
    value = float(value)
    if not math.isfinite(value):
        return "inf" if value > 0 else ("-inf" if value < 0 else "nan")
    return repr(value)


class DataWriter:
    """Collects the lines of a data file."""

    def __init__(self):
        self.lines: list[str] = [FORMAT]

    def comment(self, text: str) -> None:
        """A ``#`` line (ignored by the reader)."""
        for line in text.splitlines():
            self.lines.append(f"# {line}".rstrip())

    def word(self, key: str, value: str) -> None:
        """``key word`` (one token, no spaces)."""
        if not value or any(c.isspace() for c in value) or "#" in value:
            raise ValueError(f"data file: {key} must be one token without '#', got {value!r}")
        self.lines.append(f"{key} {value}")

    def numbers(self, key: str, values: Iterable | float | int) -> None:
        """``key count v1 .. vn`` (``count`` first, so the reader checks sizes)."""
        array = np.atleast_1d(np.asarray(values, dtype=float)).reshape(-1)
        self.lines.append(" ".join([key, str(array.size), *(_number(v) for v in array)]))

    def integers(self, key: str, values: Sequence[int] | np.ndarray | int) -> None:
        """``key count i1 .. in``."""
        array = np.atleast_1d(np.asarray(values)).reshape(-1)
        self.lines.append(" ".join([key, str(array.size), *(str(int(v)) for v in array)]))

    def begin(self, kind: str, name: str) -> None:
        """Open a section (``model`` or ``controller``)."""
        self.word(f"begin {kind}", name)

    def end(self) -> None:
        """Close the section."""
        self.lines.append("end")

    def text(self) -> str:
        """The whole file."""
        return "\n".join(self.lines) + "\n"
