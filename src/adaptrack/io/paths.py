"""What may be written where: file-name and path limits, mount points, and the kind of an existing path.

Every output is written by a rename over its path (:mod:`adaptrack.io.atomic`), which would
replace a device node, a FIFO, a socket or a symbolic link with a regular file; these checks
refuse such targets before anything is written.
"""

from __future__ import annotations

import os
from pathlib import Path

from adaptrack.errors import OutputError

__all__ = ["NAME_MAX", "check_output_file", "mount_point_problem", "path_kind", "path_length_problem", "short_name"]


#: The longest file name most file systems take (bytes): ``NAME_MAX`` of ext4, XFS, tmpfs, btrfs.
NAME_MAX = 255
#: Room kept below ``PATH_MAX`` for the files a run writes inside its folder.
_PATH_ROOM = 96


def short_name(name: str, room: int = 32) -> str:
    """``name`` cut (whole characters) so that it leaves ``room`` bytes of a file name's ``NAME_MAX``.

    The staging folder ``.<name>.staging-XXXXXXXX`` and a temporary file ``.<name>.XXXXXXXX.tmp``
    must themselves be legal names when ``<name>`` is (a 240-character scenario name is legal).
    """
    limit = NAME_MAX - room
    encoded = os.fsencode(name)
    if len(encoded) <= limit:
        return name
    return encoded[:limit].decode("utf-8", "ignore") if isinstance(name, str) else name


def path_length_problem(path: Path) -> str | None:
    """Why ``path`` cannot be created or written as named (a component or the whole too long), or ``None``."""
    absolute = Path(os.path.abspath(path))
    for part in absolute.parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            return (
                f"the name {part[:24]}... is {size} bytes, longer than a file name may be "
                f"({NAME_MAX} bytes); choose a shorter one"
            )
    size = len(os.fsencode(str(absolute)))
    limit = os.pathconf("/", "PC_PATH_MAX") if hasattr(os, "pathconf") else 4096
    if size > limit - _PATH_ROOM:
        return (
            f"the path is {size} bytes; the files inside it would pass the system's limit of {limit} bytes "
            f"(at most {limit - _PATH_ROOM}); choose a shorter one"
        )
    return None


def mount_point_problem(folder: Path) -> str | None:
    """Why an existing ``folder`` cannot be replaced as a whole (it is a mount point), or ``None``.

    A run is staged beside its folder and swapped into its place: the staging folder must be on
    the folder's own file system, and a mount point cannot be renamed ("Device or resource busy").
    """
    try:
        own, parent = folder.stat().st_dev, folder.resolve().parent.stat().st_dev
    except OSError:
        return None
    if os.path.ismount(folder) or own != parent:
        return (
            f"is a mount point (another file system than its parent's); a run replaces its folder as a "
            f"whole, so give a folder inside it (e.g. {folder / 'run'})"
        )
    return None


def path_kind(path: Path) -> str:
    """What ``path`` is, as an error names it: ``a regular file``, ``a FIFO``, ``a character device`` ..."""
    import stat

    try:
        mode = os.lstat(path).st_mode
    except OSError:
        return "missing"
    for test, word in (
        (stat.S_ISLNK, "a symbolic link"),
        (stat.S_ISREG, "a regular file"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            if word == "a symbolic link":
                target = os.path.realpath(path)
                inner = path_kind(Path(target)) if os.path.exists(target) else "nothing"
                return f"a symbolic link to {inner} ({target})"
            return word
    return "not a regular file"


def check_output_file(path: Path, what: str) -> None:
    """Refuse to write the output file ``path`` unless it is a new path or a regular file.

    Writing is a rename over the path: it would replace a device node (``/dev/full``), a FIFO,
    a socket or a symbolic link (to whatever it points at) with a regular file. A symbolic link
    to a regular file is refused too: the link, not its target, would be replaced.

    Raises:
        OutputError: Naming ``what``, the path and what it is.
    """
    path = Path(path)
    problem = path_length_problem(path)
    if problem:
        raise OutputError(f"{what} {path}: {problem}; nothing was written")
    if not os.path.lexists(path):
        return
    kind = path_kind(path)
    if kind != "a regular file":
        raise OutputError(
            f"{what} {path}: is {kind}; only a regular file or a new path is written (it would be "
            "replaced by one); nothing was written"
        )
