"""Figures rendered in forked worker processes, concurrently with the rest of a run.

A run's PNG figures are independent of each other and cost ~0.1-0.7 s each in matplotlib, while
the run's own process is busy with its CSVs and summary. :class:`PlotWorkers` forks a few
processes (one per core) when the run starts: the first imports matplotlib while the run loads
and simulates its scenario, then forks the others from itself. :meth:`PlotWorkers.submit`
hands them the backend-free :class:`~adaptrack.outputs.figure_spec.FigureSpec` objects and
:meth:`PlotWorkers.collect` returns the PNG bytes, the same bytes
:func:`~adaptrack.outputs.render.png_bytes` gives in the run's process.

The workers never outlive the run: they die with it (``PR_SET_PDEATHSIG``, so even SIGKILL of
the run ends them), a signal to the run ends them before it exits (:meth:`PlotWorkers.close`
from the run's ``finally``), Ctrl-C reaches them as the default SIGINT (they end silently), and
a figure whose worker died is drawn by the run's own process instead.
"""

from __future__ import annotations

import ctypes
import os
import signal
import threading
from typing import TYPE_CHECKING, cast

from adaptrack.sim.jobs import usable_cores

if TYPE_CHECKING:
    from multiprocessing.connection import Connection

    from adaptrack.outputs.figure_spec import FigureSpec

__all__ = ["PlotWorkers", "usable_cores"]

_PR_SET_PDEATHSIG = 1


def _cost(spec: FigureSpec) -> int:
    """A job's relative cost (a figure's: its panels and legend entries), to hand out the dearest first."""
    cost = getattr(spec, "cost", None)  # (another job, e.g. the report's scene: report.SceneJob)
    return int(cost) if cost is not None else sum(4 + len(panel.traces) for panel in spec.panels)


def render_job(spec) -> bytes:
    """What a worker returns for a job: a figure's PNG, or another job's ``render()`` bytes."""
    render = getattr(spec, "render", None)
    if render is not None:
        return render()
    from adaptrack.outputs.render import png_bytes, render_matplotlib

    return png_bytes(render_matplotlib(spec))


def _import_matplotlib() -> None:
    """Import what drawing needs.

    Matplotlib's import is most of a first figure's cost; a warm-up drawing was measured to save
    nothing on the figures after it.
    """
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401

    from adaptrack.outputs import render as plot_render  # noqa: F401


def _die_with(parent: int) -> bool:
    """Ask the kernel to SIGKILL this process when ``parent`` dies; ``False`` if it already has."""
    try:
        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass
    return os.getppid() == parent


def _serve(conn) -> None:
    """Render every spec received until ``None`` (or the run ends)."""
    while True:
        job = conn.recv()
        if job is None:
            return
        key, spec = job
        conn.send_bytes(render_job(spec))


def _first_worker(conns: list, parent: int) -> None:
    """The first worker: import matplotlib once, fork the others from itself, serve ``conns[0]``.

    The others inherit the imported matplotlib, so the run pays its import once, while it loads
    and simulates its scenario.
    """
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_DFL)  # the run's handlers raise exceptions meant for the run
    if not _die_with(parent):  # the run died before prctl took effect
        return
    devnull = os.open(os.devnull, os.O_RDWR)
    os.dup2(devnull, 0)
    os.dup2(devnull, 1)  # the run's standard output is the run's alone
    _import_matplotlib()
    me = os.getpid()
    for conn in conns[1:]:
        if os.fork() == 0:  # another worker, child of this one: dies with it, so with the run
            for other in conns:
                if other is not conn:
                    other.close()
            if _die_with(me):
                _serve(conn)
            return
        conn.close()
    _serve(conns[0])


def _child(conns: list, parent: int) -> None:
    code = 0
    try:
        _first_worker(conns, parent)
    except BaseException:  # noqa: BLE001 - a worker never shows a traceback; its figure is redrawn by the run
        code = 1
    finally:
        os._exit(code)  # no atexit handlers, no flush of the run's stdio buffers


class PlotWorkers:
    """Forked processes that draw figures to PNG bytes.

    Use as a context manager around the run (so an exception or a signal ends the workers)::

        with PlotWorkers(n) as workers:
            outcome = prepared.execute()
            workers.submit(specs)
            ...  # CSVs, summary
            pngs = workers.collect()

    Args:
        count: Number of workers (0: none; every figure is then drawn by :meth:`collect` in this
            process).
    """

    #: Workers at most, whatever the machine (matplotlib's memory per worker is ~100 MB).
    MAX_WORKERS = 4

    def __init__(self, count: int):
        self._conns: list = []  # one duplex pipe per worker
        self._pending: list[tuple[str, FigureSpec]] = []
        self._done: dict[str, bytes] = {}
        self._specs: dict[str, FigureSpec] = {}
        self._feeder: threading.Thread | None = None
        self._feeding = False  # a feeder thread is running (it stops when nothing is left)
        self._lock = threading.Lock()
        self._idle: list = []  # workers waiting for a figure
        self._pid: int | None = None
        self._wake: tuple[int, int] | None = None  # a pipe: a submit wakes the feeder waiting on busy workers
        if count <= 0:
            return
        from multiprocessing.connection import Pipe  # (not imported for a run without workers: --no-plots)

        parent = os.getpid()
        try:
            pipes = [Pipe(duplex=True) for _ in range(count)]
            pid = os.fork()
        except OSError:  # no process (or pipe) to be had: the run draws its figures itself
            return
        if pid == 0:  # the first worker (it forks the others)
            for ours, _ in pipes:
                ours.close()
            _child([theirs for _, theirs in pipes], parent)
        self._pid = pid
        for ours, theirs in pipes:
            theirs.close()
            self._conns.append(ours)
        self._idle = list(self._conns)
        try:
            self._wake = os.pipe()
            os.set_blocking(self._wake[1], False)  # a full pipe already wakes the feeder: never wait on it
        except OSError:
            self._wake = None

    @classmethod
    def for_figures(cls, n_figures: int) -> PlotWorkers:
        """As many workers as cores and figures allow (none on a single core: nothing would overlap)."""
        cores = usable_cores()
        return cls(min(cores, n_figures, cls.MAX_WORKERS) if cores > 1 else 0)

    @property
    def count(self) -> int:
        """Number of workers started."""
        return len(self._conns)

    @property
    def submitted(self) -> set[str]:
        """File names of the figures submitted so far."""
        return set(self._specs)

    @property
    def pid(self) -> int | None:
        """Process id of the first worker (the others are its children), ``None`` without workers."""
        return self._pid

    def submit(self, specs) -> None:
        """Hand figures to the workers; returns at once (a thread feeds them one at a time).

        May be called more than once (figures whose data are complete early go first); the
        dearest figure of those waiting goes to the next idle worker.
        """
        with self._lock:
            for spec in specs:
                self._specs[spec.filename] = spec
                self._pending.append((spec.filename, spec))
            self._pending.sort(key=lambda item: -_cost(item[1]))
            if self._idle and self._pending and self._feeding and self._wake is not None:
                try:  # the feeder waits on busy workers: an idle one has work now
                    os.write(self._wake[1], b"!")
                except BlockingIOError:
                    pass
            if self._idle and self._pending and not self._feeding:
                self._feeding = True
                self._feeder = threading.Thread(target=self._feed, name="adaptrack-plot-feeder", daemon=True)
                self._feeder.start()

    def on_result(self, prepared, *, scene: bool = False):
        """``on_result`` for :meth:`PreparedRun.execute <adaptrack.scenario.runner.PreparedRun.execute>`.

        Each figure goes to the workers as soon as the results it shows are final.

        Those of the controller under test alone (estimates, identification) as soon as its
        run has ended, the others once the last controller's has (while the
        integration-accuracy estimates are computed); with ``scene``, the report's 3-D
        animation (:class:`~adaptrack.outputs.report.SceneJob`, under its ``filename``) first of all.
        ``None`` without workers.
        """
        if not self.count:
            return None
        from adaptrack.outputs.figures.registry import figure_entries
        from adaptrack.outputs.plots import prepared_specs

        wanted = list(prepared.file.scenario.outputs.plots)
        first, last = prepared.controllers[0].name, prepared.controllers[-1].name
        finished = {}

        def on_result(name, result) -> None:
            finished[name] = result
            if name == first and scene and result.time.size >= 2:
                from adaptrack.outputs.report import SceneJob

                self.submit([SceneJob(prepared, result)])
            if name == last:
                self.submit(prepared_specs(prepared, finished, [k for k in wanted if f"{k}.png" not in self.submitted]))
            elif name == first:
                self.submit(prepared_specs(prepared, finished, [k for k in wanted if figure_entries()[k].main_only]))

        return on_result

    def _feed(self) -> None:
        """Send each idle worker the next figure, receive its PNG; a worker that fails is dropped."""
        try:
            self._feed_until_done()
        except (OSError, ValueError, EOFError):  # the pipes were closed under it: the run is ending
            with self._lock:
                self._feeding = False

    def _next(self):
        """The next (worker, figure) to send, or ``None``; ends the feeding when nothing is left."""
        with self._lock:
            if self._idle and self._pending:
                return self._idle.pop(), self._pending.pop(0)
            return None

    def _feed_until_done(self) -> None:
        from multiprocessing.connection import wait

        busy: dict[Connection, str] = {}
        while True:
            job = self._next()
            while job is not None:
                conn, (key, spec) = job
                try:
                    conn.send((key, spec))
                    busy[conn] = key
                except (OSError, ValueError):  # the worker is gone: its figure goes back
                    with self._lock:
                        self._pending.insert(0, (key, spec))
                job = self._next()
            if not busy:
                with self._lock:
                    if not (self._idle and self._pending):  # (a submit may have come meanwhile)
                        self._feeding = False
                        return
                continue
            wake = [] if self._wake is None else [self._wake[0]]
            for conn in wait(list(busy) + wake):
                if conn in wake:  # a submit: hand it out (the loop's top), then wait again
                    os.read(conn, 4096)
                    continue
                conn = cast("Connection", conn)  # a worker's end (the wake fd was skipped)
                key = busy.pop(conn)
                try:
                    png = conn.recv_bytes()
                except (EOFError, OSError):  # died (or was ended): the run draws this one itself
                    continue
                with self._lock:
                    self._done[key] = png
                    self._idle.append(conn)

    def collect(self) -> dict[str, bytes]:
        """PNG bytes of every submitted figure, by file name, in the order submitted.

        Waits for the workers; a figure that no worker delivered is drawn here (so an error in it
        surfaces in the run, with its traceback).
        """
        while True:
            with self._lock:
                feeder = self._feeder if self._feeding else None
            if feeder is None:
                break
            feeder.join()
        missing = [key for key in self._specs if key not in self._done]
        for key in missing:
            self._done[key] = render_job(self._specs[key])
        return {key: self._done[key] for key in self._specs}

    def close(self, *, kill: bool = False) -> None:
        """End the workers and reap them: ask idle ones to stop, or (``kill``) SIGKILL them at once.

        Workers still drawing (figures submitted and not collected) are killed either way.
        """
        kill = kill or self._feeding
        if self._pid is not None:
            if kill:  # the other workers die with the first one (PR_SET_PDEATHSIG)
                try:
                    os.kill(self._pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            else:
                for conn in self._conns:
                    try:
                        conn.send(None)
                    except (OSError, ValueError):
                        pass
            try:
                os.waitpid(self._pid, 0)
            except ChildProcessError:
                pass
            self._pid = None
        if self._feeder is not None:  # its workers are gone: it ends on their closed pipes
            self._feeder.join(timeout=10.0)
        for conn in self._conns:
            conn.close()
        self._conns, self._idle = [], []
        if self._wake is not None:
            for fd in self._wake:
                os.close(fd)
            self._wake = None

    def __enter__(self) -> PlotWorkers:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(kill=exc_type is not None)
