"""A meshcat server subprocess, bound to 127.0.0.1 by default, that dies with its run.

The server runs in the run's own process group (a Ctrl-C at the terminal reaches both), is
stopped by :meth:`ViewerServer.close` on normal exit, on an exception and (through the CLI's
handlers, which raise) on SIGINT, SIGTERM and SIGHUP; and it asks the kernel to send it
SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), which covers even SIGKILL of the run.
"""

from __future__ import annotations

import atexit
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
import webbrowser

from adaptrack.viz.scene import VizError

__all__ = ["ViewerServer", "wait_for_user"]


class ViewerServer:
    """Context manager running a meshcat server in the caller's process group.

    The web server listens on ``host`` only (meshcat's own ``meshcat-server`` listens on every
    interface); the ZMQ control socket is always on 127.0.0.1. Leaving the context (or
    :meth:`close`) closes the ZMQ socket, sends SIGTERM to the server and SIGKILL after
    ``kill_timeout`` seconds, so no process is left behind and nothing waits for a browser.
    The server also exits when this process dies (``PR_SET_PDEATHSIG``).

    Args:
        host: Interface the web page is served on.
        port: Web port; the first free port from 7000 if ``None``.
        startup_timeout: Seconds to wait for the server to come up.
        request_timeout: Seconds a single viewer command may take before failing.

    Attributes:
        vis: The ``meshcat.Visualizer`` connected to the server (after :meth:`start`).
        url: The viewer page URL.
        pid: Process id of the server.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int | None = None,
        *,
        startup_timeout: float = 30.0,
        request_timeout: float = 60.0,
    ):
        self.host = host
        self.port = port
        self.startup_timeout = startup_timeout
        self.request_timeout = request_timeout
        self.proc: subprocess.Popen | None = None
        self.vis = None
        self.url: str | None = None
        self.zmq_url: str | None = None
        self._socket = None

    @property
    def pid(self) -> int | None:
        """Server process id (``None`` before :meth:`start`)."""
        return None if self.proc is None else self.proc.pid

    def start(self) -> ViewerServer:
        """Start the server and connect a visualizer. Idempotent."""
        if self.proc is not None:
            return self
        args = [sys.executable, "-u", "-m", "adaptrack.viz._bridge", "--host", self.host, "--parent", str(os.getpid())]
        if self.port is not None:
            args += ["--port", str(int(self.port))]
        self._stderr = tempfile.TemporaryFile()
        self.proc = subprocess.Popen(
            args,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            stdin=subprocess.DEVNULL,
        )
        atexit.register(self.close)
        try:
            lines = self._read_urls()
            self.zmq_url, self.url = lines["zmq_url"], lines["web_url"]
            self.vis = self._connect()
        except BaseException:
            self.close()
            raise
        return self

    def _read_urls(self) -> dict[str, str]:
        found: dict[str, str] = {}
        deadline = time.monotonic() + self.startup_timeout
        buf = b""
        assert self.proc is not None and self.proc.stdout is not None  # started, stdout piped
        out = self.proc.stdout
        while len(found) < 2:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or self.proc.poll() is not None:
                self._stderr.seek(0)
                err = self._stderr.read().decode("utf-8", "replace")[-2000:]
                raise VizError(f"meshcat server did not start (exit code {self.proc.poll()})\n{err}")
            ready, _, _ = select.select([out], [], [], min(remaining, 0.2))
            if not ready:
                continue
            chunk = os.read(out.fileno(), 4096)
            if not chunk:
                continue
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                key, _, value = line.decode("utf-8", "replace").strip().partition("=")
                if key in ("zmq_url", "web_url"):
                    found[key] = value
        out.close()
        return found

    def _connect(self):
        import meshcat
        import zmq
        from meshcat.visualizer import ViewerWindow

        window = ViewerWindow.__new__(ViewerWindow)  # no server start, no print
        window.server_proc = None
        window.zmq_url = self.zmq_url
        window.web_url = self.url
        sock = ViewerWindow.context.socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVTIMEO, int(self.request_timeout * 1000))
        sock.setsockopt(zmq.SNDTIMEO, int(self.request_timeout * 1000))
        sock.connect(self.zmq_url)
        window.zmq_socket = sock
        self._socket = sock
        return meshcat.Visualizer(window=window)

    def open_browser(self) -> bool:
        """Open the viewer page in the default browser. Returns whether one was launched."""
        try:
            assert self.url is not None  # started (else: no browser, as before)
            return bool(webbrowser.open(self.url, new=2))
        except Exception:  # noqa: BLE001 - no browser is not an error
            return False

    def wait(self, timeout: float | None = None, *, prompt: str | None = None) -> str:
        """Keep the server up until Enter, Ctrl-C or ``timeout`` seconds (see wait_for_user)."""
        return wait_for_user(timeout, prompt=prompt)

    def close(self, kill_timeout: float = 3.0) -> None:
        """Disconnect and stop the server (SIGTERM, then SIGKILL). Idempotent."""
        if self._socket is not None:
            try:
                self._socket.close(linger=0)
            except Exception:  # noqa: BLE001
                pass
            self._socket = None
        proc, self.proc = self.proc, None
        if proc is None:
            return
        try:
            atexit.unregister(self.close)
        except Exception:  # noqa: BLE001
            pass
        if proc.poll() is None:
            try:
                proc.send_signal(signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                proc.wait(kill_timeout)
            except subprocess.TimeoutExpired:
                try:
                    proc.kill()
                except ProcessLookupError:
                    pass
                proc.wait(kill_timeout)
        if proc.stdout is not None and not proc.stdout.closed:
            proc.stdout.close()
        self._stderr.close()

    def __enter__(self) -> ViewerServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()


def wait_for_user(timeout: float | None = None, *, prompt: str | None = None, stream=None) -> str:
    """Block until the user presses Enter, hits Ctrl-C, or ``timeout`` seconds pass.

    When standard input is not readable (closed, at end of file, or captured as under
    pytest / CI), only the timeout counts; with neither, it returns at once.

    Args:
        timeout: Seconds, or ``None`` for no limit.
        prompt: Printed first, if given.
        stream: The input stream (``sys.stdin`` by default).

    Returns:
        ``"enter"``, ``"interrupt"``, ``"timeout"`` or ``"no-input"``.
    """
    stream = sys.stdin if stream is None else stream
    if prompt:
        print(prompt, flush=True)
    deadline = None if timeout is None else time.monotonic() + max(float(timeout), 0.0)
    interactive = True
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):
        interactive = False
    try:
        while True:
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                return "timeout"
            if not interactive:
                if deadline is None:
                    return "no-input"
                assert remaining is not None  # a deadline
                time.sleep(min(remaining, 0.2))
                continue
            ready, _, _ = select.select([fd], [], [], 0.2 if remaining is None else min(remaining, 0.2))
            if ready:
                line = stream.readline()
                if line:
                    return "enter"
                interactive = False  # end of file: only the timeout is left
    except KeyboardInterrupt as exc:
        if getattr(exc, "signum", signal.SIGINT) != signal.SIGINT:
            raise  # SIGTERM / SIGHUP turned into an exception by the CLI: the run must end
        return "interrupt"
