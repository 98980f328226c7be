"""Numba's on-disk cache of the compiled kernels, and the line a first compile prints.

The kernels of :mod:`adaptrack.engines._kernels` (the plain loops), :mod:`adaptrack.engines._kernels_laws`
(the general loop) are compiled by Numba on their first call and cached on disk
(``cache=True``): in ``NUMBA_CACHE_DIR`` when it is set, else in ``__pycache__`` beside the
sources. The first run of a fresh installation therefore waits seconds before its first step;
:func:`announce_compile` says so, once per process, before the wait, and says nothing once the
cache holds the kernels.
"""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

__all__ = ["COMPILE_COST", "announce_compile", "cached"]

#: What the first compile of each set of kernels costs, as the progress line says it: measured with
#: an empty ``NUMBA_CACHE_DIR`` on the 2-core development machine (``benchmarks/first_run.py``):
#: ``run panda_payload --no-plots`` 5.5 s more CPU on its first run; the general loop's kernels
#: (``run two_link_composite --no-plots``) about 17 s more; the 1-DOF closed form's one kernel
#: about 1 s.
COMPILE_COST = {"gradient": "about 5-10 s", "general": "about 15-30 s", "scalar": "about 1-2 s"}

#: Per set: its module, and the kernel-name prefix of its cached files (``!`` before it: any but those).
_SETS = {
    "gradient": ("_kernels", "!scalar_rk4-"),
    "general": ("_kernels_laws", ""),
    "scalar": ("_kernels", "scalar_rk4-"),
}
_WHAT = {"gradient": "the numba engine's", "general": "the general loop's", "scalar": "the 1-DOF closed form's"}
_ANNOUNCED: set[str] = set()
_LOCK = threading.Lock()


def cached(module: str, kernel: str = "") -> bool:
    """Whether Numba's cache holds any kernel of ``adaptrack.<module>`` whose name starts with ``kernel``.

    ``kernel`` ``"!name"``: any kernel but those whose name starts with ``name``. Looks where
    Numba puts the index files (``<module>.<kernel>-<line>.py<version>.nbi``): under
    ``NUMBA_CACHE_DIR`` when set, else in ``__pycache__`` beside the module.
    """
    excluded = kernel[1:] if kernel.startswith("!") else None
    pattern = f"{module}.*.nbi" if excluded is not None else f"{module}.{kernel}*.nbi"
    folder = os.environ.get("NUMBA_CACHE_DIR")
    found = Path(folder).rglob(pattern) if folder else (Path(__file__).parent / "__pycache__").glob(pattern)
    return any(excluded is None or not p.name.startswith(f"{module}.{excluded}") for p in found)


def announce_compile(which: str = "gradient") -> None:
    """Say once per process, on stderr, that Numba is about to compile kernels it has not cached.

    Args:
        which: ``"gradient"`` (the plain loops' kernels), ``"general"`` (the general loop's) or
            ``"scalar"`` (the 1-DOF closed form's one kernel).
    """
    with _LOCK:
        if which in _ANNOUNCED:
            return
        _ANNOUNCED.add(which)
        if not cached(*_SETS[which]):
            print(
                f"adaptrack: compiling {_WHAT[which]} kernels, once for this installation ({COMPILE_COST[which]}; "
                "later runs load them from Numba's cache)",
                file=sys.stderr,
                flush=True,
            )
