"""Building an exported package: the compiler command of its Makefile, from Python.

:func:`build` compiles ``src/adaptrack_controller.cpp`` into ``build/libadaptrack_controller.so``
with the machine's C++ compiler against the installed Pinocchio found as :mod:`adaptrack.engines.native`
finds it (``-lpinocchio_default``: its compiled instantiations; no Boost.Python, no Python):
the same flags as the package's ``Makefile`` and ``CMakeLists.txt``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from adaptrack.engines.native import DEFINES  # Pinocchio's interface definitions, as for the native bridge
from adaptrack.errors import InvalidParameter

__all__ = ["build", "command"]


#: Every symbol resolved at link time (Linux): a Pinocchio without one of the instantiations that
#: adaptrack/pinocchio_calls.hpp declares fails the build with the symbol's name, not a later dlopen.
NO_UNDEFINED = ("-Wl,--no-undefined",) if sys.platform.startswith("linux") else ()


def command(folder: Path, output: Path, extra: tuple[str, ...] = ()) -> list[str]:
    """The compiler command line building ``folder``'s library into ``output``.

    Raises:
        NativeUnavailable: No compiler, or the installed Pinocchio's headers / library not found.

    """
    from adaptrack.engines.native import toolchain

    chain = toolchain()
    includes = [i for i in chain.includes if "python" not in Path(i).name.lower()]
    return [
        chain.compiler,
        "-O2",
        "-ffp-contract=off",
        "-std=c++17",
        "-fPIC",
        "-w",
        "-shared",
        *extra,
        *(f"-D{d}" for d in DEFINES),
        f"-I{folder / 'include'}",
        *(f"-I{i}" for i in includes),
        str(folder / "src" / "adaptrack_controller.cpp"),
        "-o",
        str(output),
        f"-L{chain.libdir}",
        "-lpinocchio_default",
        f"-Wl,-rpath,{chain.libdir}",
        *NO_UNDEFINED,
    ]


def build(folder: str | Path, *, output: str | Path | None = None, extra: tuple[str, ...] = ()) -> Path:
    """Compile the package in ``folder`` (atomically: a failed build leaves no library).

    Args:
        folder: The exported package.
        output: The library to write (default ``build/libadaptrack_controller.so``).
        extra: More compiler flags (e.g. ``-DADAPTRACK_TEST_ALLOCATE_IN_STEP`` in the tests).

    Returns:
        The library's path.

    Raises:
        InvalidParameter: Not a package, or it did not compile (the compiler's last lines).

    """
    folder = Path(folder).resolve()
    if not (folder / "manifest.json").is_file():
        raise InvalidParameter(f"{folder}: not an adaptrack export (no manifest.json)")
    target = Path(output) if output is not None else folder / "build" / "libadaptrack_controller.so"
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        done = subprocess.run(command(folder, Path(tmp), tuple(extra)), capture_output=True, text=True)
        if done.returncode != 0:
            lines = [line for line in done.stderr.splitlines() if "error" in line] or done.stderr.splitlines()[-3:]
            raise InvalidParameter(
                f"{folder}: the controller library did not compile (exit {done.returncode}): {' | '.join(lines)[-400:]}"
            )
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target
