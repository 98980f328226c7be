"""A run's output folder as one transaction: staged beside the target, swapped in at the end.

Every file of a run is written into a staging folder created beside the target
(``.<name>.staging-<random>`` in the same parent, so on the same file system). When all of
them are written, :meth:`RunFolder.commit` puts the staging folder in the target's place in
one step: ``renameat2(RENAME_EXCHANGE)`` swaps the two folders atomically (Linux >= 3.15),
then the earlier run, now under the staging name, is deleted. Until that swap, the target is
untouched; after it, the target holds the new run and nothing of the earlier one. On any
failure or signal before the swap (:meth:`RunFolder.abort`, or leaving the ``with`` block by
an exception) the staging folder is removed, and so are parent folders this run created.

Opening the folder is itself the check that the target can be written: it refuses a target
that is a file, a folder that holds something other than an earlier run (the whole folder is
replaced, so it must be one), and a file system without room for the estimated output; it
creates the staging folder, which fails on a read-only or unwritable parent. The CLI opens
the folder *before* the simulation, so these failures cost nothing.

What "an earlier run" is: an empty folder, or one holding ``summary.json``.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import os
import shutil
import signal
import sys
import tempfile
from pathlib import Path

from adaptrack.errors import OutputError
from adaptrack.io.paths import mount_point_problem, path_kind, path_length_problem, short_name

__all__ = [
    "RunFolder",
    "Terminated",
    "abort_open_folders",
    "file_manifest",
    "install_signal_handlers",
    "raise_if_signalled",
]

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
#: Signals held back while the folders are swapped and the earlier run deleted.
_HELD = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
#: Free space kept beyond the estimate [bytes].
_MARGIN = 1 << 20
#: Folders opened and neither committed nor aborted (see :func:`abort_open_folders`).
_OPEN: list[RunFolder] = []


def abort_open_folders() -> None:
    """Abort every open :class:`RunFolder`: the last line of defence of the CLI on a signal.

    A signal can arrive between the creation of a folder and the ``try`` that would abort it;
    the CLI calls this on its way out, so no staging folder is ever left behind.
    """
    for folder in list(_OPEN):
        folder.abort()


class Terminated(KeyboardInterrupt):
    """Raised by the CLI's SIGTERM/SIGHUP handler, so a run ends as on Ctrl-C (cleanup runs).

    Attributes:
        signum: The signal's number.
    """

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


#: Signals received by the handlers of :func:`install_signal_handlers` (numbers, in order).
_RECEIVED: list[int] = []
#: Code whose frames must not see an exception from a signal handler: a ctypes callback prints
#: and drops it.
_FOREIGN_CALLBACKS = ("ctypes",)


def _on_signal(signum, frame) -> None:
    """SIGINT, SIGTERM, SIGHUP: raise :class:`Terminated` (SIGINT: ``KeyboardInterrupt``).

    Raised where it is safe; inside a foreign callback it is only recorded, and
    :func:`raise_if_signalled` (called before a folder is committed) raises it later.
    """
    _RECEIVED.append(signum)
    native = sys.modules.get("adaptrack.engines.native")
    if native is not None:  # a build of the native bridge (on any thread) stops with the run, now
        native.stop_builds(signum)
    filename = frame.f_code.co_filename if frame is not None else ""
    if any(f"{os.sep}{name}{os.sep}" in filename for name in _FOREIGN_CALLBACKS):
        return
    if filename.endswith(f"{os.sep}weakref.py") or (frame is not None and frame.f_code.co_name == "__del__"):
        return  # a weak-reference callback or a finalizer: Python would print the exception and drop it
    raise KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def install_signal_handlers() -> dict:
    """Make SIGINT, SIGTERM and SIGHUP end the process through an exception, so cleanup runs.

    Returns:
        The previous handlers, by signal number (to restore them); empty outside the main
        thread, where Python cannot install handlers.
    """
    _RECEIVED.clear()
    previous = {}
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        try:
            previous[signum] = signal.signal(signum, _on_signal)
        except (ValueError, OSError):  # not the main thread: leave the handlers alone
            pass
    return previous


def raise_if_signalled() -> None:
    """Raise the exception of a signal that was received but could not be raised at once."""
    if _RECEIVED:
        signum = _RECEIVED[0]
        raise KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically; ``False`` when the system cannot (no renameat2)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def file_manifest(folder: Path, names: list[str]) -> dict[str, dict]:
    """``{name: {"bytes": size, "sha256": hex digest}}`` of files in ``folder``, sorted by name."""
    out = {}
    for name in sorted(names):
        digest = hashlib.sha256()
        size = 0
        with open(folder / name, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
                size += len(block)
        out[name] = {"bytes": size, "sha256": digest.hexdigest()}
    return out


class RunFolder:
    """The output folder of one run, written as a whole or not at all.

    Args:
        target: The folder the run's files end up in.
        estimate: Expected size of the outputs [bytes], checked against the free space.
        what: How the folder is named in messages ("output folder", "--out").

    Attributes:
        target: The final folder.
        staging: Where the files are written until :meth:`commit`.
        names: Files written so far (relative names, registered by :meth:`path`).

    Raises:
        OutputError: The target is a file, holds something that is not an earlier run, its
            file system has too little free space, or the staging folder cannot be created
            (read-only, permissions, a file in the way).
    """

    def __init__(self, target: str | os.PathLike, estimate: int = 0, *, what: str = "output folder"):
        self.target = Path(target)
        self.what = what
        self.names: list[str] = []
        self._created: list[Path] = []
        self.committed = False
        self.staging: Path | None = None
        self._check_target()
        parent = self._make_parents()
        try:
            # Registered before the folder exists, with signals held while it is created and
            # recorded: whatever happens next, abort() (or abort_open_folders()) removes it.
            _OPEN.append(self)
            previous = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
            try:
                self.staging = Path(tempfile.mkdtemp(prefix=f".{short_name(self.target.name)}.staging-", dir=parent))
            except OSError as exc:
                raise self._error(f"cannot create a folder in {parent}", exc) from None
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous)
            os.chmod(self.staging, 0o777 & ~_umask())  # mkdtemp makes 0700; a run folder gets the usual mode
            self._check_space(parent, estimate)
        except BaseException:
            self.abort()
            raise

    # -- checks -----------------------------------------------------------------------------

    def _error(self, message: str, exc: OSError | None = None, *, written: bool = False) -> OutputError:
        reason = f" ({exc.strerror})" if exc is not None and exc.strerror else ""
        if not written:
            return OutputError(f"{self.what} {self.target}: {message}{reason}; nothing was written")
        state = "left as it was" if self.target.exists() else "not created"
        return OutputError(f"{self.what} {self.target}: {message}{reason}; the folder was {state}")

    def _check_target(self) -> None:
        target = self.target
        problem = path_length_problem(target)
        if problem:
            raise self._error(problem)
        if target.is_symlink() and not target.exists():
            raise self._error("is a dangling symbolic link")
        if target.exists():
            if not target.is_dir():
                kind = path_kind(target)
                raise self._error("is a file, not a folder" if kind == "a regular file" else f"is {kind}, not a folder")
            problem = mount_point_problem(target)
            if problem:
                raise self._error(problem)
            try:
                entries = [p.name for p in target.iterdir()]
            except OSError as exc:
                raise self._error("cannot be listed", exc) from None
            if entries and "summary.json" not in entries:
                shown = ", ".join(sorted(entries)[:5]) + (", ..." if len(entries) > 5 else "")
                raise self._error(
                    f"exists and is not an earlier run (no summary.json; holds {shown}); the whole folder is "
                    f"replaced by a run, so choose a new or empty folder"
                )

    def _make_parents(self) -> Path:
        parent = self.target.parent
        missing = []
        probe = parent
        while not probe.exists():
            if probe.is_symlink():
                raise self._error(f"{probe} is a dangling symbolic link")
            missing.append(probe)
            probe = probe.parent
        if not probe.is_dir():
            raise self._error(f"{probe} is a file, not a folder")
        for folder in reversed(missing):
            try:
                folder.mkdir()
            except FileExistsError:
                continue
            except OSError as exc:
                self._remove_parents()
                raise self._error(f"cannot create {folder}", exc) from None
            self._created.append(folder)
        return parent

    def _check_space(self, parent: Path, estimate: int) -> None:
        try:
            usage = shutil.disk_usage(parent)
        except OSError as exc:
            raise self._error(f"cannot query the free space of {parent}", exc) from None
        if estimate + _MARGIN > usage.free:
            raise self._error(
                f"needs about {_mib(estimate + _MARGIN)} for the outputs, {_mib(usage.free)} free on its file system"
            )

    def _remove_parents(self) -> None:
        for folder in reversed(self._created):
            try:
                folder.rmdir()
            except OSError:
                pass
        self._created = []

    # -- writing ----------------------------------------------------------------------------

    def path(self, name: str) -> Path:
        """Where to write the output file ``name`` (in the staging folder); registers it."""
        if name not in self.names:
            self.names.append(name)
        assert self.staging is not None  # created by __init__
        return self.staging / name

    def manifest(self) -> dict[str, dict]:
        """Size and sha256 of every registered file written so far."""
        assert self.staging is not None  # created by __init__
        return file_manifest(self.staging, [n for n in self.names if (self.staging / n).exists()])

    def commit(self) -> None:
        """Put the staged run in the target's place; the earlier run is deleted.

        SIGINT, SIGTERM and SIGHUP are held back from the swap until the earlier run is
        deleted, so a signal leaves either the earlier run or the new one, never a mix.

        Raises:
            OutputError: The swap failed (the target is then unchanged).
        """
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD)
        try:
            raise_if_signalled()  # a signal swallowed on its way (e.g. in a ctypes callback) ends the run here
            self._swap()
            self.committed = True
            self._created = []
            if self in _OPEN:
                _OPEN.remove(self)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)

    def _swap(self) -> None:
        target, staging = self.target, self.staging
        assert staging is not None  # created by __init__
        try:
            if not target.exists():
                os.rename(staging, target)
                return
            if not _exchange(staging, target):
                old = staging.with_name(staging.name.replace(".staging-", ".old-"))
                os.rename(target, old)
                os.rename(staging, target)
                staging = old
            shutil.rmtree(staging, ignore_errors=True)  # the earlier run, now under the staging name
        except OSError as exc:
            raise self._error("cannot move the new run into place", exc, written=True) from None

    def abort(self) -> None:
        """Remove the staging folder (and created parents); the target is left as it was. Idempotent."""
        if self in _OPEN:
            _OPEN.remove(self)
        if self.committed:
            return
        staging = self.staging
        if staging is not None and staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
        self._remove_parents()

    def __enter__(self) -> RunFolder:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            if not self.committed:
                self.abort()
            return
        self.abort()
        if isinstance(exc, OSError):
            raise self._error("cannot write the outputs", exc, written=True) from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _mib(size: int) -> str:
    return f"{size / 2**20:.1f} MiB"
