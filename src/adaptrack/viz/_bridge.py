"""meshcat server subprocess bound to one host (``python -m adaptrack.viz._bridge``).

meshcat 0.3.2's ``meshcat-server`` takes no host option and its tornado app listens on all
interfaces (``app.listen(port)``) even though it prints ``http://127.0.0.1``. This entry point
runs meshcat's own ``ZMQWebSocketBridge`` with the web server bound to ``--host`` and the ZMQ
control socket always on 127.0.0.1.
"""

from __future__ import annotations

import argparse
import os
import sys


def _die_with_parent(parent: int) -> None:
    """Ask Linux for SIGTERM when the parent dies (even by SIGKILL); exit now if it already has."""
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the parent's close() and atexit remain
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        sys.exit(0)


def main(argv=None) -> None:
    """Start the bridge, print ``zmq_url=`` and ``web_url=`` lines, serve until killed."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=None)
    parser.add_argument("--parent", type=int, default=None, help="exit when this process dies")
    args = parser.parse_args(argv)
    if args.parent is not None:
        _die_with_parent(args.parent)

    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    web_host = args.host

    class _Bridge(ZMQWebSocketBridge):
        def make_app(self):  # noqa: D102
            app = super().make_app()
            listen = app.listen

            def bound_listen(port, **kwargs):
                return listen(port, address=web_host, **kwargs)

            app.listen = bound_listen
            return app

    bridge = _Bridge(host="127.0.0.1", port=args.port)
    if web_host in ("0.0.0.0", "", "::"):  # every interface: name this machine, as others reach it
        import socket

        shown = socket.gethostname()
    else:
        shown = f"[{web_host}]" if ":" in web_host else web_host
    bridge.web_url = f"http://{shown}:{bridge.fileserver_port}/static/"
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    devnull = open(os.devnull, "w")  # noqa: SIM115 - the parent stops reading our stdout
    sys.stdout = devnull
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
