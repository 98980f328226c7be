r"""The native loop: Pinocchio's C++ algorithms called from the compiled (Numba) loop itself.

:mod:`adaptrack.compiled` runs one RK4 step as a Python loop of Pinocchio calls and compiled
kernels; what remains is the Python in between (the call into each binding, the NumPy array
each binding returns, the dispatch into each kernel). This module removes it: a small C++
bridge (``_native.cpp``, shipped with the package) exposes the step's Pinocchio calls (ABA,
RNEA, the joint-torque and body regressors, the joint Jacobian) as C functions, and the loops
of :mod:`adaptrack._native_kernels` call them straight from Numba, once per simulation chunk.

The bridge is compiled on first use with the machine's C++ compiler against the installed
Pinocchio's own headers and libraries (about a minute, once per installation), cached under
``$ADAPTRACK_CACHE`` (default ``~/.cache/adaptrack``), keyed by the source, the Pinocchio and
Python versions and the flags. Until it exists the simulation runs on the compiled path it has
always had; results are the same to the last bit (``tests/test_native.py``).

``ADAPTRACK_NATIVE`` selects the behaviour:

- ``auto`` (default): use the bridge when it is built; otherwise start building it in a
  background process and run this simulation without it;
- ``build``: build it now if needed (blocking) and use it; an error if it cannot be built;
- ``off``: never use it.

``adaptrack native`` prints the status, ``adaptrack native --build`` builds it.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from dataclasses import dataclass
from pathlib import Path

from .errors import AdaptrackError

try:  # POSIX file locks guard the shared cache
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

SOURCE = Path(__file__).with_name("_native.cpp")
MODES = ("auto", "build", "off")
# Pinocchio's interface definitions (its CMake config's INTERFACE_COMPILE_DEFINITIONS).
DEFINES = (
    "NDEBUG",
    "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
    "BOOST_MPL_LIMIT_LIST_SIZE=30",
    "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "BOOST_FUSION_INVOKE_MAX_ARITY=12",
)
FLAGS = ("-O2", "-std=c++17", "-shared", "-fPIC", "-w")


class NativeUnavailable(AdaptrackError):
    """The native bridge cannot be built or loaded here (the message says why)."""


@dataclass(frozen=True)
class Toolchain:
    """Where the installed Pinocchio keeps its headers and libraries, and the compiler."""

    compiler: str
    includes: tuple[str, ...]
    libdir: str
    libraries: tuple[str, ...]
    pinocchio: str

    def command(self, output: Path) -> list[str]:
        """The compiler command line building the bridge into ``output``."""
        # (macOS: Python's own symbols resolve when the interpreter loads the bridge)
        platform = ["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else []
        return [
            self.compiler, *FLAGS, *platform, *(f"-D{d}" for d in DEFINES), *(f"-I{i}" for i in self.includes),
            str(SOURCE), "-o", str(output), f"-L{self.libdir}", *(f"-l{lib}" for lib in self.libraries),
            f"-Wl,-rpath,{self.libdir}",
        ]

    def key(self) -> str:
        """Cache key: source, versions, command line."""
        digest = hashlib.sha256(SOURCE.read_bytes())
        digest.update(" ".join(self.command(Path("out"))).encode())
        digest.update(f"{self.pinocchio} {sys.version_info[:2]} {sys.platform}".encode())
        return digest.hexdigest()[:16]


def mode() -> str:
    """``ADAPTRACK_NATIVE`` (``auto`` when unset); an error naming the allowed values."""
    value = os.environ.get("ADAPTRACK_NATIVE", "auto").strip().lower() or "auto"
    if value not in MODES:
        raise NativeUnavailable(f"ADAPTRACK_NATIVE={value!r}: allowed values are {', '.join(MODES)}")
    return value


def cache_dir() -> Path:
    """``$ADAPTRACK_CACHE``, else ``$XDG_CACHE_HOME/adaptrack``, else ``~/.cache/adaptrack``."""
    if os.environ.get("ADAPTRACK_CACHE"):
        return Path(os.environ["ADAPTRACK_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "adaptrack"


def toolchain() -> Toolchain:
    """Locate the compiler and the installed Pinocchio's headers, Eigen, Boost.Python and libraries."""
    import pinocchio

    if fcntl is None:
        raise NativeUnavailable(f"the native loop is not supported on {sys.platform} (it needs POSIX file locks)")
    compiler = os.environ.get("CXX") or next(
        (c for c in ("c++", "g++", "clang++") if shutil.which(c)), None)
    if compiler is None:
        raise NativeUnavailable("no C++ compiler (c++, g++ or clang++; or set CXX)")
    # pinocchio/__init__.py lives in <prefix>/lib/pythonX.Y/site-packages/pinocchio (pip's
    # cmeel wheels, conda, robotpkg alike); the headers in <prefix>/include.
    prefix = Path(pinocchio.__file__).resolve().parents[4]
    include = prefix / "include"
    includes = [str(include)]
    if not (include / "pinocchio" / "algorithm" / "aba.hpp").is_file():
        raise NativeUnavailable(f"Pinocchio's headers are not under {include}")
    if (include / "eigen3" / "Eigen" / "Core").is_file():
        includes.append(str(include / "eigen3"))
    elif not (include / "Eigen" / "Core").is_file():
        raise NativeUnavailable(f"Eigen's headers are not under {include} (pip install cmeel-eigen)")
    includes.append(sysconfig.get_paths()["include"])
    libdir = prefix / "lib"
    python = f"boost_python{sys.version_info[0]}{sys.version_info[1]}"
    for lib in ("pinocchio_default", python):
        if not any(libdir.glob(f"lib{lib}.so*")) and not any(libdir.glob(f"lib{lib}*.dylib")):
            raise NativeUnavailable(f"lib{lib} is not in {libdir}")
    return Toolchain(compiler, tuple(includes), str(libdir), ("pinocchio_default", python), pinocchio.__version__)


def library_path(chain: Toolchain | None = None) -> Path:
    """Where the bridge for this installation is (or will be) cached."""
    chain = chain or toolchain()
    return cache_dir() / f"native-{chain.key()}" / "adaptrack_native.so"


def build(chain: Toolchain | None = None) -> Path:
    """Compile the bridge into the cache unless it is there (atomic; one build at a time)."""
    chain = chain or toolchain()
    target = library_path(chain)
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target.parent / "build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a second builder waits here, then finds the result
        if target.is_file():
            return target
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=target.parent)
        os.close(fd)
        try:
            done = subprocess.run(chain.command(Path(tmp)), capture_output=True, text=True)
        except OSError as exc:
            os.unlink(tmp)
            raise NativeUnavailable(f"the C++ compiler {chain.compiler!r} did not start: {exc.strerror}") from None
        if done.returncode != 0:
            os.unlink(tmp)
            log = target.parent / "build.log"
            log.write_text(" ".join(chain.command(Path(tmp))) + "\n\n" + done.stderr)
            raise NativeUnavailable(f"the native bridge did not compile (the compiler's output: {log})")
        os.replace(tmp, target)
    (target.parent / "build.failed").unlink(missing_ok=True)
    return target


class Bridge:
    """The loaded bridge: ctypes for object addresses, LLVM's symbol table for the Numba loops."""

    def __init__(self, path: Path):
        import llvmlite.binding as llvm

        self.path = path
        self._lib = ctypes.PyDLL(str(path))  # PyDLL: the address calls need the GIL held
        for name in ("adaptrack_model_address", "adaptrack_data_address"):
            fn = getattr(self._lib, name)
            fn.restype, fn.argtypes = ctypes.c_void_p, [ctypes.py_object]
        self._lib.adaptrack_model_sizes.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int64)]
        llvm.load_library_permanently(str(path))
        from . import _native_kernels

        self.kernels = _native_kernels.KERNELS

    def address(self, model, data) -> tuple[int, int]:
        """The C++ addresses behind a ``pinocchio.Model`` and its ``pinocchio.Data``, checked."""
        m = self._lib.adaptrack_model_address(model)
        d = self._lib.adaptrack_data_address(data)
        if not m or not d:
            raise NativeUnavailable("not a pinocchio.Model / pinocchio.Data of the Pinocchio this bridge was built for")
        sizes = (ctypes.c_int64 * 3)()
        self._lib.adaptrack_model_sizes(m, sizes)
        if tuple(sizes) != (model.nq, model.nv, model.njoints):
            raise NativeUnavailable(f"the bridge reads the model as (nq, nv, njoints) = {tuple(sizes)}, "
                                    f"Python as {(model.nq, model.nv, model.njoints)}: built for another Pinocchio")
        return m, d


_bridge: Bridge | None = None
_failure: str | None = None


def bridge(wait: bool | None = None) -> Bridge | None:
    """The loaded bridge, or ``None`` when it is off or not built yet (see the module's modes).

    Args:
        wait: Build now if needed (``ADAPTRACK_NATIVE=build``); ``None`` follows the mode.

    Raises:
        NativeUnavailable: with ``wait`` (or mode ``build``) when it cannot be built or loaded.
    """
    global _bridge, _failure
    if _bridge is not None:
        return _bridge
    current = mode()
    if current == "off" and not wait:
        return None
    wait = current == "build" if wait is None else wait
    if _failure is not None and not wait:
        return None
    try:
        chain = toolchain()
        path = library_path(chain)
        if not path.is_file():
            if not wait:
                _build_in_background(path)
                return None
            build(chain)
        _bridge = Bridge(path)
    except (NativeUnavailable, OSError) as exc:
        _failure = str(exc)
        if wait:
            raise NativeUnavailable(str(exc)) from None
        return None
    return _bridge


_background: Path | None = None


def _build_in_background(path: Path) -> None:
    """Start one detached build, unless one failed before for this key or is running.

    A failed build is not retried on its own (``build.failed`` says why); ``adaptrack native
    --build`` retries it and, when it succeeds, clears the marker.
    """
    global _background
    marker = path.parent / "build.failed"
    if marker.exists() or _background is not None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        lock = open(path.parent / "build.lock", "w")
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return  # a build is running
    lock.close()
    _background = path
    code = ("import sys\nfrom pathlib import Path\nfrom adaptrack import native\n"
            "try:\n    native.build()\nexcept Exception as exc:\n"
            f"    Path({str(marker)!r}).write_text(str(exc))\n    sys.exit(1)\n")
    subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL, start_new_session=True,
                     env={**os.environ, "ADAPTRACK_NATIVE": "off"})


def background_build() -> Path | None:
    """The library a background build was started for by this process, if one was."""
    return _background


def status() -> dict:
    """What ``adaptrack native`` prints: mode, toolchain, cache path, built or not, why not."""
    out: dict = {"mode": os.environ.get("ADAPTRACK_NATIVE", "auto")}
    try:
        chain = toolchain()
    except NativeUnavailable as exc:
        out["available"] = False
        out["reason"] = str(exc)
        return out
    path = library_path(chain)
    out.update(available=True, compiler=chain.compiler, pinocchio=chain.pinocchio, library=str(path),
               built=path.is_file())
    failed = path.parent / "build.failed"
    if failed.exists():
        out["last_failure"] = failed.read_text().strip()
    return out
