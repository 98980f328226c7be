r"""The native engine's library: the step loops in C++, calling Pinocchio's C++ directly.

A small C++ bridge (``_native.cpp`` and the headers under ``adaptrack/cpp``, shipped with the
package) holds the whole step loop of every plan (continuous RK4, sampled, the general loop of
the modified laws and the realistic plant, the 1-DOF closed form) on the workspace that
:mod:`adaptrack.engines.compiled` builds in Python; :class:`adaptrack.engines.native_bridge.Bridge`
loads it with ctypes.

It is compiled on first use, with the machine's C++ compiler against the installed Pinocchio's
own headers and its compiled instantiations (``libpinocchio_default``), once per installation:
the first run that needs it says so on one line and waits for the build (about 10 s of CPU and
0.65 GB of memory). The result is cached under ``$ADAPTRACK_CACHE`` (default
``~/.cache/adaptrack``), keyed by the sources' bytes, the Pinocchio and Python versions and the
flags. ``adaptrack native --build`` builds it ahead (e.g. in an image).

The cache is verified before anything is loaded from it: the library's sha256, recorded at
build time beside it, must match, and neither the library nor its folder may be writable by
others than their owner (whoever can write there would run code in every process that loads
it). When it cannot be built (no C++ compiler, Pinocchio's headers missing) or does not verify
or load, runs go to the reference engine (the NumPy loops: the same results to rounding,
several times slower) with one warning line saying why, and ``adaptrack native`` says why too.
A failed build is not retried by every run: ``adaptrack native --build`` retries it.

``ADAPTRACK_NATIVE`` selects the behaviour:

- ``auto`` (default): use the bridge, building it first if needed; the reference engine when
  it cannot be built or loaded;
- ``build``: the same, but an error when it cannot be built or loaded;
- ``off``: never use it (the reference engine runs).

``adaptrack native`` prints the status (built, verified, a build running since when and in
which process, the last failure); ``adaptrack native --build`` builds it, or says that it
loaded the one already built.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from adaptrack.engines.native_bridge import Bridge, NativeUnavailable

try:  # POSIX file locks guard the shared cache
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]  # a missing optional module

SOURCE = Path(__file__).with_name("_native.cpp")
#: The headers it includes (adaptrack/controller.hpp, the controller's sample shared with the
#: exported library; adaptrack/pinocchio_calls.hpp, the declarations of Pinocchio's compiled
#: instantiations), under this include folder.
INCLUDE = Path(__file__).resolve().parent.parent / "cpp"  # adaptrack/cpp, shared with adaptrack.deploy


def sources() -> tuple[Path, ...]:
    """The files the bridge is compiled from: ``_native.cpp`` and the headers under :data:`INCLUDE`."""
    return (SOURCE, *sorted(INCLUDE.rglob("*.hpp")))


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
# -ffp-contract=off and no fast-math: the same results on every machine and build, to the last bit.
FLAGS = ("-O2", "-ffp-contract=off", "-std=c++17", "-shared", "-fPIC", "-w")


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
            self.compiler,
            *FLAGS,
            *platform,
            *(f"-D{d}" for d in DEFINES),
            *(f"-I{i}" for i in self.includes),
            f"-I{INCLUDE}",
            str(SOURCE),
            "-o",
            str(output),
            f"-L{self.libdir}",
            *(f"-l{lib}" for lib in self.libraries),
            f"-Wl,-rpath,{self.libdir}",
        ]

    def key(self) -> str:
        """Cache key: source, versions, command line."""
        digest = hashlib.sha256()
        for path in sources():
            digest.update(path.relative_to(INCLUDE.parent).as_posix().encode() + b"\0" + path.read_bytes())
        # The command line without the sources' own paths: every checkout of the same source
        # (worktrees, a wheel, a clone) shares one build.
        line = " ".join(self.command(Path("out"))).replace(str(SOURCE), SOURCE.name).replace(str(INCLUDE), INCLUDE.name)
        digest.update(line.encode())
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


_TOOLCHAINS: dict[tuple[str | None, bool], Toolchain | NativeUnavailable] = {}


def toolchain(check: bool = True) -> Toolchain:
    """Locate the compiler and the installed Pinocchio's headers, Eigen, Boost.Python and libraries.

    Looked up once per process, ``$CXX`` and ``check``.

    Args:
        check: Also run the compiler (``--version``: a process) to see that it works; needed
            to build, not to find and load a library already built (the cache key holds the
            compiler's name, not its answer).

    Raises:
        NativeUnavailable: Naming what is missing.
    """
    key = (os.environ.get("CXX"), check)
    if key not in _TOOLCHAINS:
        try:
            _TOOLCHAINS[key] = _locate_toolchain(check)
        except NativeUnavailable as exc:
            _TOOLCHAINS[key] = exc
    found = _TOOLCHAINS[key]
    if isinstance(found, NativeUnavailable):
        raise NativeUnavailable(str(found))
    return found


def _locate_toolchain(check: bool = True) -> Toolchain:
    import pinocchio

    if fcntl is None:
        raise NativeUnavailable(f"the native loop is not supported on {sys.platform} (it needs POSIX file locks)")
    compiler = os.environ.get("CXX") or next((c for c in ("c++", "g++", "clang++") if shutil.which(c)), None)
    if compiler is None:
        raise NativeUnavailable("no C++ compiler (c++, g++ or clang++; or set CXX)")
    if check:
        _check_compiler(compiler)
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


def _check_compiler(compiler: str) -> None:
    """A compiler that cannot even say its version cannot build: refuse before starting a build."""
    try:
        done = subprocess.run([compiler, "--version"], capture_output=True, timeout=30)
    except OSError as exc:
        raise NativeUnavailable(f"the C++ compiler {compiler!r} did not start: {exc.strerror}") from None
    except subprocess.TimeoutExpired:
        raise NativeUnavailable(f"the C++ compiler {compiler!r} did not answer `--version` within 30 s") from None
    if done.returncode != 0:
        raise NativeUnavailable(
            f"the C++ compiler {compiler!r} does not work (`{compiler} --version` exited {done.returncode})"
        )


def library_path(chain: Toolchain | None = None) -> Path:
    """Where the bridge for this installation is (or will be) cached."""
    chain = chain or toolchain()
    return cache_dir() / f"native-{chain.key()}" / "adaptrack_native.so"


def digest_path(library: Path) -> Path:
    """The file holding the library's sha256, written at build time."""
    return library.with_name(library.name + ".sha256")


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def verify(library: Path) -> None:
    """Check the cached library before loading it: ownership, permissions, a library, recorded sha256.

    Raises:
        NativeUnavailable: Naming the file and what is wrong with it (a file that cannot be
            read, too: every cache fault is one reason, never an ``OSError`` or a decoding error).
    """
    try:
        _verify(library)
    except OSError as exc:
        raise NativeUnavailable(
            f"{exc.filename or library}: cannot be checked ({exc.strerror or exc}); not "
            "loaded (rebuild it with `adaptrack native --build`)"
        ) from None


def _verify(library: Path) -> None:
    for item in (library.parent, library):
        info = item.stat()
        if hasattr(os, "getuid") and info.st_uid != os.getuid():
            raise NativeUnavailable(f"{item} belongs to another user (uid {info.st_uid}); not loaded")
        if info.st_mode & 0o022:
            raise NativeUnavailable(
                f"{item} is writable by group or others (mode {info.st_mode & 0o777:o}); not "
                "loaded (chmod go-w it, or rebuild)"
            )
    record = digest_path(library)
    if not record.is_file():
        raise NativeUnavailable(
            f"{library} has no recorded sha256 ({record.name}); rebuild it with `adaptrack native --build`"
        )
    expected = _recorded_digest(record)
    _check_shared_library(library)
    actual = _sha256(library)
    if actual != expected:
        raise NativeUnavailable(
            f"{library} does not match its recorded sha256 (truncated or replaced); rebuild it "
            "with `adaptrack native --build`"
        )


def _recorded_digest(record: Path) -> str:
    """The sha256 recorded in ``record`` (``<64 hex digits>  <name>``), read as bytes.

    Raises:
        NativeUnavailable: The record is not such a line (not text, cut short, tampered).
    """
    data = record.read_bytes()[:4096]
    fields = data.split()
    digest = fields[0] if fields else b""
    if len(digest) != 64 or not all(c in b"0123456789abcdef" for c in digest):
        raise NativeUnavailable(
            f"{record} does not hold a sha256 (64 hex digits): corrupt or cut short; rebuild "
            "with `adaptrack native --build`"
        )
    return digest.decode("ascii")


#: The first bytes of a shared library: ELF (Linux), Mach-O 64-bit (macOS, either byte order).
_LIBRARY_MAGIC = (b"\x7fELF", b"\xcf\xfa\xed\xfe", b"\xfe\xed\xfa\xcf")


def _check_shared_library(library: Path) -> None:
    """A file that cannot be a shared library (empty, not ELF / Mach-O) is refused before its digest.

    Raises:
        NativeUnavailable: Naming the file and its size.
    """
    size = library.stat().st_size
    with open(library, "rb") as handle:
        head = handle.read(4)
    if size == 0 or head not in _LIBRARY_MAGIC:
        what = "is empty" if size == 0 else f"is not a shared library ({size} bytes, starts {head!r})"
        raise NativeUnavailable(f"{library} {what}; not loaded (rebuild it with `adaptrack native --build`)")


def _running_marker(folder: Path) -> Path:
    return folder / "build.running"


def build(chain: Toolchain | None = None) -> tuple[Path, bool]:
    """Compile the bridge into the cache unless a verified one is there (atomic; one build at a time).

    Returns:
        ``(library, built)``: ``built`` is False when a verified library was already there.

    Raises:
        NativeUnavailable: The compiler did not start or the source did not compile (the
            compiler's output is in ``build.log``, the reason in ``build.failed``).
    """
    chain = chain or toolchain()
    target = library_path(chain)
    folder = target.parent
    folder.mkdir(parents=True, exist_ok=True, mode=0o755)
    with open(folder / "build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # a second builder waits here, then finds the result
        _remove_stale_leftovers(folder)  # (holding the lock: whatever a builder left, its build is over)
        if target.is_file():
            try:
                verify(target)
                return target, False
            except NativeUnavailable:
                pass  # not trusted: built again below
        marker = _running_marker(folder)
        marker.write_text(json.dumps({"pid": os.getpid(), "started": time.time()}))
        print(f"adaptrack: {BUILD_NOTICE} into {folder} ...", file=sys.stderr, flush=True)
        started = time.perf_counter()
        try:
            _compile(chain, target)
        except NativeUnavailable as exc:
            (folder / "build.failed").write_text(str(exc))
            raise
        finally:
            marker.unlink(missing_ok=True)
        print(f"adaptrack: native engine built in {time.perf_counter() - started:.0f} s", file=sys.stderr, flush=True)
    (folder / "build.failed").unlink(missing_ok=True)
    return target, True


def _compile(chain: Toolchain, target: Path) -> None:
    fd, tmp = tempfile.mkstemp(prefix=_PARTIAL_PREFIX, suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        try:
            returncode, stderr = run_compiler(chain.command(Path(tmp)), Path(tmp), _running_marker(target.parent))
        except OSError as exc:
            raise NativeUnavailable(f"the C++ compiler {chain.compiler!r} did not start: {exc.strerror}") from None
        if returncode != 0:
            log = target.parent / "build.log"
            log.write_text(" ".join(chain.command(Path(tmp))) + "\n\n" + stderr)
            raise NativeUnavailable(f"the native bridge did not compile (the compiler's output: {log})")
        os.chmod(tmp, 0o755)
        _commit_library(Path(tmp), target)
    finally:
        Path(tmp).unlink(missing_ok=True)  # (gone once committed; any failure or signal: removed)


#: Name prefix of a library being built (``mkstemp``): anything so named in a cache folder whose
#: lock nobody holds was left by a build that died.
_PARTIAL_PREFIX = "partial-"


def _commit_library(built: Path, target: Path) -> None:
    """Record ``built``'s sha256 and move it to ``target``, each step atomic (temporary file, rename).

    The record first: a signal between the two renames leaves a record that does not match the
    library in place, which :func:`verify` refuses and the next build replaces.
    """
    record = digest_path(target)
    fd, staged = tempfile.mkstemp(prefix=_PARTIAL_PREFIX, suffix=".sha256", dir=target.parent)
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(f"{_sha256(built)}  {target.name}\n")
        os.chmod(staged, 0o644)
        os.replace(staged, record)
    finally:
        Path(staged).unlink(missing_ok=True)
    os.replace(built, target)


def _remove_stale_leftovers(folder: Path) -> None:
    """Remove what a build that died left in ``folder``: partial libraries and records, its marker.

    Called with the folder's build lock held: no build is running there, so every partial file
    (and the ``tmp*.so`` of builds before the ``partial-`` prefix) and the ``build.running``
    marker are stale (a build killed by SIGKILL, or the machine stopping, cannot clean up).
    """
    for pattern in (f"{_PARTIAL_PREFIX}*", "tmp*.so"):
        for path in folder.glob(pattern):
            path.unlink(missing_ok=True)
    _running_marker(folder).unlink(missing_ok=True)


#: The compiler's supervisor (``python -I -S -c``; the standard library only): started by the
#: build as its child, it asks the kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``,
#: Linux; even when the parent is killed by SIGKILL), starts the compiler in a process group of
#: its own and, on SIGTERM, SIGINT or SIGHUP (or its parent's death), kills that whole group
#: (the driver ``c++`` and its ``cc1plus``, ``as``, ``ld``) with SIGKILL, reaps every one of them
#: (it is their subreaper, ``PR_SET_CHILD_SUBREAPER``: no zombie is left), removes the
#: partial library and, if the parent is gone, the parent's ``build.running`` marker.
#: Arguments: parent pid, partial library, marker, compiler command.
_SUPERVISOR = r"""
import ctypes, json, os, signal, subprocess, sys
parent, partial, marker, command = int(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4:]
SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)
try:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    libc.prctl(36, 1, 0, 0, 0)  # PR_SET_CHILD_SUBREAPER: the compiler's orphans are reaped here
except (OSError, AttributeError):
    pass
child = None
def clean(signum, frame):
    signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    if child is not None:
        try:
            os.killpg(child.pid, signal.SIGKILL)
        except OSError:
            pass
        while True:  # every process of the build, orphans included (not child.wait(): its lock
            try:     # may be held by the wait this handler interrupted)
                os.waitpid(-1, 0)
            except ChildProcessError:
                break
    for path in (partial,):
        try:
            os.unlink(path)
        except OSError:
            pass
    if os.getppid() != parent:
        try:
            with open(marker) as handle:
                if int(json.load(handle)["pid"]) == parent:
                    os.unlink(marker)
        except (OSError, ValueError, KeyError, TypeError):
            pass
    os._exit(128 + signum)
signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
for signum in SIGNALS:
    signal.signal(signum, clean)
if os.getppid() != parent:  # the parent died before the kernel was asked
    clean(signal.SIGTERM, None)
def start():
    os.setpgid(0, 0)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)
try:
    child = subprocess.Popen(command, preexec_fn=start)
except OSError as exc:
    print(f"cannot start {command[0]}: {exc.strerror}", file=sys.stderr)
    os._exit(127)
finally:
    signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)
sys.exit(child.wait())
"""


def run_compiler(command: list[str], partial: Path, marker: Path) -> tuple[int, str]:
    """Run the compiler ``command`` as a child that dies with this process and leaves nothing half-made.

    The compiler runs under :data:`_SUPERVISOR`, in a process group of its own: when this
    process ends the build early (an exception, SIGINT / SIGTERM / SIGHUP through the command
    line's handlers) it stops the supervisor, which kills the whole group and removes
    ``partial``; when this process is killed outright (SIGKILL) the kernel tells the supervisor
    (``PR_SET_PDEATHSIG``), which does the same and removes ``marker``. What a build can still
    leave (the machine stopping) is removed by the next build (:func:`_remove_stale_leftovers`).

    Args:
        command: The compiler's command line, writing ``partial``.
        partial: The library being written [path].
        marker: This build's ``build.running`` marker.

    Returns:
        ``(exit status, the compiler's stderr)``.

    Raises:
        OSError: The supervisor (Python itself) did not start.
    """
    if not command or shutil.which(command[0]) is None:
        raise FileNotFoundError(2, "not found", command[0] if command else "")
    supervisor = subprocess.Popen(
        [sys.executable, "-I", "-S", "-c", _SUPERVISOR, str(os.getpid()), str(partial), str(marker), *command],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
    )
    _SUPERVISORS.append(supervisor)
    try:
        _, stderr = supervisor.communicate()
    except BaseException:  # a signal (KeyboardInterrupt, Terminated) or an error here: stop the build now
        _stop_supervisor(supervisor)
        raise
    finally:
        if supervisor in _SUPERVISORS:
            _SUPERVISORS.remove(supervisor)
    stopped = getattr(supervisor, "stopped", None)
    if stopped:
        raise BuildStopped(stopped)
    return supervisor.returncode, stderr


class BuildStopped(KeyboardInterrupt):
    """A build stopped by :func:`stop_builds`: the run is ending on a signal, not a compiler failure.

    Attributes:
        signum: The signal that ended the run (the command line reports it, exit 128 + signum).
    """

    def __init__(self, signum: int):
        super().__init__(f"the native build was stopped (signal {signum})")
        self.signum = signum


#: The supervisors of the builds running in this process (:func:`stop_builds`).
_SUPERVISORS: list[subprocess.Popen] = []


def stop_builds(signum: int = 15) -> None:
    """Stop every native build of this process now (called from the signal handler).

    A build on another thread would otherwise run on for a minute while the run waits for that
    thread. Each supervisor gets SIGTERM and kills its compiler's process group; the build's thread
    then raises :class:`BuildStopped`, and removes the partial library and its marker.
    """
    import signal

    for supervisor in list(_SUPERVISORS):
        supervisor.stopped = signum  # type: ignore[attr-defined]  # a mark on the Popen, read with getattr
        try:
            supervisor.send_signal(signal.SIGTERM)
        except OSError:
            pass


def _stop_supervisor(supervisor: subprocess.Popen) -> None:
    """SIGTERM to the supervisor (it kills the compiler's group and cleans up), then wait for it."""
    import signal

    try:
        supervisor.send_signal(signal.SIGTERM)
        supervisor.wait(timeout=30)
    except subprocess.TimeoutExpired:  # pragma: no cover - the supervisor does not answer
        supervisor.kill()
        supervisor.wait()
    except OSError:
        pass


_bridge: Bridge | None = None
_failure: str | None = None
#: Loading is done once, by one thread (a run's simulations may start side by side).
_LOAD_LOCK = threading.Lock()


def _load(path: Path) -> Bridge:
    """Verify and load ``path``; any failure is a :class:`NativeUnavailable` saying why."""
    verify(path)
    try:
        return Bridge(path)
    except (OSError, AttributeError, RuntimeError, ImportError) as exc:
        raise NativeUnavailable(f"{path} did not load as the native bridge ({type(exc).__name__}: {exc})") from None


def bridge(wait: bool | None = None) -> Bridge | None:
    """The loaded bridge (built first if needed), or ``None`` when it is off or cannot be built or loaded.

    A bridge that cannot be built, verified or loaded is reported once, as one warning line on
    stderr (the reference engine runs instead); :func:`status` keeps the reason.

    Args:
        wait: ``True``: build now if needed and raise when that fails (as ``ADAPTRACK_NATIVE=build``);
            ``False``: only load a library already built, never build; ``None`` follows the mode.

    Raises:
        NativeUnavailable: with ``wait`` (or mode ``build``) when it cannot be built or loaded.
    """
    if _bridge is not None:
        return _bridge
    with _LOAD_LOCK:
        return _bridge_locked(wait)


def _bridge_locked(wait: bool | None) -> Bridge | None:
    global _bridge, _failure
    if _bridge is not None:
        return _bridge
    current = mode()
    if current == "off" and not wait:
        return None
    must = current == "build" if wait is None else wait
    if _failure is not None and not must:
        return None
    path = None
    try:
        chain = toolchain(check=False)  # (loading a built library needs no working compiler)
        path = library_path(chain)
        failed = path.parent / "build.failed"
        if wait is False and not path.is_file():
            return None  # (only a library already built was asked for)
        if must or not path.is_file():
            if not must and failed.is_file():  # (auto: a failed build is not retried by every run)
                raise NativeUnavailable(
                    f"its last build failed ({failed.read_text().strip()}); `adaptrack native --build` retries it"
                )
            build(toolchain(check=True))
        _bridge = _load(path)
    except (NativeUnavailable, OSError) as exc:
        _failure = str(exc)
        if must:
            raise NativeUnavailable(str(exc)) from None
        print(f"adaptrack: warning: {FALLBACK.format(reason=exc)}", file=sys.stderr)
        return None
    return _bridge


def unavailable() -> str | None:
    """Why the native engine cannot run here now, or ``None`` (the bridge is loaded, built first if needed).

    Raises:
        NativeUnavailable: In mode ``build``, when the bridge cannot be built or loaded.
    """
    current = mode()
    if current == "off":
        return "ADAPTRACK_NATIVE=off"
    try:
        if bridge() is not None:
            return None
    except NativeUnavailable as exc:
        if current == "build":
            raise
        return str(exc)
    return _failure or "not loaded"


def pending() -> str | None:
    """Without building anything: why the native engine will not run here, or ``None`` (it can).

    For listings (``adaptrack engines``): a bridge not built yet but buildable counts as usable
    (the first run that needs it builds it).
    """
    try:
        current = mode()
    except NativeUnavailable as exc:
        return str(exc)
    if current == "off":
        return "ADAPTRACK_NATIVE=off"
    if _bridge is not None:
        return None
    if _failure is not None:
        return _failure
    try:
        chain = toolchain(check=False)
    except NativeUnavailable as exc:
        return str(exc)
    path = library_path(chain)
    failed = path.parent / "build.failed"
    if not path.is_file() and failed.is_file():
        return f"its last build failed ({failed.read_text().strip()}); `adaptrack native --build` retries it"
    return None


def build_running(folder: Path) -> dict | None:
    """``{"pid", "started"}`` of a build running in ``folder`` (lock held, process alive), or ``None``."""
    marker = _running_marker(folder)
    try:
        info = json.loads(marker.read_text())
        os.kill(int(info["pid"]), 0)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    try:
        with open(folder / "build.lock") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            fcntl.flock(lock, fcntl.LOCK_UN)
        return None  # nobody holds the lock: a stale marker
    except OSError:
        return info


#: The line a first run prints before it waits for the build. Cost: ``adaptrack native --build``
#: under /usr/bin/time -v on the 2-core development machine (the bridge that declares Pinocchio's
#: algorithms and links their compiled instantiations, adaptrack/pinocchio_calls.hpp: 8.5 s
#: user+system CPU, 0.64 GB peak RSS, 25 s wall at load average ~6; the one that included the
#: algorithm headers: 74 s, 3.0 GB). docs/engines.md.
BUILD_NOTICE = (
    "building the native engine, once for this installation (about 10 s of CPU and 0.65 GB of memory; "
    "`adaptrack native --build` does it ahead)"
)
#: The warning when the native engine cannot run and the reference engine does instead.
FALLBACK = "native engine not used, the reference engine runs (same results, slower): {reason}"


def status() -> dict:
    """What ``adaptrack native`` prints: mode, toolchain, cache path, built, verified, running, last failure."""
    out: dict = {"mode": os.environ.get("ADAPTRACK_NATIVE", "auto")}
    try:
        chain = toolchain()
    except NativeUnavailable as exc:
        out["available"] = False
        out["reason"] = str(exc)
        return out
    path = library_path(chain)
    out.update(
        available=True, compiler=chain.compiler, pinocchio=chain.pinocchio, library=str(path), built=path.is_file()
    )
    if path.is_file():
        try:
            verify(path)
            out["verified"] = True
        except NativeUnavailable as exc:
            out["verified"] = False
            out["not_loaded"] = str(exc)
    if path.parent.is_dir():
        running = build_running(path.parent)
        if running is not None:
            started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(running["started"])))
            out["build_running"] = f"since {started} (pid {running['pid']})"
    failed = path.parent / "build.failed"
    if failed.exists():
        out["last_failure"] = failed.read_text().strip()
    if _failure is not None and "not_loaded" not in out:
        out["not_loaded"] = _failure
    return out
