"""Reading YAML with bounds: file size, nesting depth, alias expansion.

A scenario or sweep file is small; a hostile one is not. A 1 KB "billion laughs" file (anchors
of aliases of anchors) expands to gigabytes once converted to plain Python, 5000 nested
brackets exhaust the recursion of ruamel's composer, and a symlink to ``/dev/zero`` never ends.
This module reads a file with a size cap and only as a regular file, then walks ruamel's event
stream (the parser is a state machine, not recursive) before anything is composed, counting
the nesting depth and the number of nodes the document has *once every alias is expanded*
(each anchor's subtree size is recorded as it closes; an alias adds that size). A document
beyond the limits is refused with one line naming the file and the line of the offending node.

Limits (module constants): :data:`MAX_FILE_BYTES`, :data:`MAX_DEPTH`, :data:`MAX_NODES`.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError
from ruamel.yaml.events import (
    AliasEvent,
    MappingEndEvent,
    MappingStartEvent,
    ScalarEvent,
    SequenceEndEvent,
    SequenceStartEvent,
)

from adaptrack.errors import ScenarioError

__all__ = ["MAX_DEPTH", "MAX_FILE_BYTES", "MAX_NODES", "check_events", "load_text", "read_file"]

#: Largest scenario or sweep file read [bytes] (the bundled ones are under 4 KB).
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of mappings and sequences (the schema needs 6).
MAX_DEPTH = 32
#: Most nodes (scalars, mappings, sequences) after alias expansion.
MAX_NODES = 100_000


def read_file(path: Path, what: str = "scenario file") -> bytes:
    """The bytes of a regular file of at most :data:`MAX_FILE_BYTES`.

    Args:
        path: The file (symlinks are followed; the target must be a regular file).
        what: How the file is named in messages ("scenario file", "sweep file").

    Raises:
        ScenarioError: Missing, unreadable, not a regular file (a device, FIFO, folder), or
            larger than the cap.
    """
    try:
        info = os.stat(path)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read {what} ({exc.strerror})") from None
    if stat.S_ISDIR(info.st_mode):
        raise ScenarioError(f"{path}: cannot read {what} (is a folder)")
    if not stat.S_ISREG(info.st_mode):
        raise ScenarioError(f"{path}: cannot read {what} (not a regular file: a device, FIFO or socket)")
    if info.st_size > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: {what} is {info.st_size} bytes; the limit is {MAX_FILE_BYTES} bytes")
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)  # the file may have grown since stat
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read {what} ({exc.strerror})") from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: {what} is over {MAX_FILE_BYTES} bytes (the limit)")
    return data


def _line(event: Any) -> str:
    mark = getattr(event, "start_mark", None)
    return f":{mark.line + 1}" if mark is not None else ""


def check_events(yaml: YAML, text: str, where: str) -> None:
    """Walk the event stream of ``text`` and refuse documents beyond the limits.

    Args:
        yaml: The loader that will compose the document (its version and type are used).
        text: The YAML text.
        where: Prefix of messages (the file, or the file and the ``--set`` key).

    Raises:
        ScenarioError: Nesting deeper than :data:`MAX_DEPTH`, more than :data:`MAX_NODES`
            nodes after alias expansion, or an alias inside its own anchor (a recursive
            document).
        YAMLError: Invalid YAML (the caller turns it into its own message).
    """
    sizes: dict[str, int] = {}  # anchor -> expanded size of its node
    stack: list[list[Any]] = [[None, 0]]  # open collections: [anchor, expanded size so far]
    open_anchors: set[str] = set()
    total = 0
    for event in yaml.parse(text):
        if isinstance(event, (MappingStartEvent, SequenceStartEvent)):
            if len(stack) > MAX_DEPTH:
                raise ScenarioError(f"{where}{_line(event)}: nesting deeper than {MAX_DEPTH} levels (the limit)")
            stack.append([event.anchor, 1])
            if event.anchor:
                open_anchors.add(event.anchor)
            size = 1
        elif isinstance(event, (MappingEndEvent, SequenceEndEvent)):
            anchor, size = stack.pop()
            if anchor:
                sizes[anchor] = size
                open_anchors.discard(anchor)
            stack[-1][1] += size
            continue
        elif isinstance(event, ScalarEvent):
            size = 1
            if event.anchor:
                sizes[event.anchor] = 1
            stack[-1][1] += 1
        elif isinstance(event, AliasEvent):
            if event.anchor in open_anchors:
                raise ScenarioError(
                    f"{where}{_line(event)}: alias *{event.anchor} refers to its own anchor (a recursive document)"
                )
            size = sizes.get(event.anchor, 1)  # an unknown anchor: the composer reports it
            stack[-1][1] += size
        else:
            continue
        total += size
        if total > MAX_NODES:
            raise ScenarioError(
                f"{where}{_line(event)}: more than {MAX_NODES} values once aliases are expanded (the limit)"
            )


def load_text(text: str, where: str, *, typ: str = "rt") -> Any:
    """Parse ``text`` as YAML 1.2 after :func:`check_events`.

    Args:
        text: The YAML text.
        where: Prefix of messages (the file, or the file and the ``--set`` key).
        typ: ruamel loader type (``"rt"`` keeps line numbers, ``"safe"`` plain Python).

    Returns:
        The composed document.

    Raises:
        ScenarioError: Beyond the limits (see :func:`check_events`).
        YAMLError: Invalid YAML.
    """
    yaml = YAML(typ=typ)
    yaml.version = (1, 2)
    check_events(yaml, text, where)
    return yaml.load(text)


def yaml_problem(exc: YAMLError) -> str:
    """The short description of a ruamel error (its ``problem``, else the first line)."""
    return getattr(exc, "problem", None) or str(exc).splitlines()[0]
