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


def main(argv=None) -> None:
    """Start the bridge, print ``zmq_url=`` and ``web_url=`` lines, serve until killed."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=None)
    args = parser.parse_args(argv)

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
    shown = web_host if web_host not in ("0.0.0.0", "", "::") else "127.0.0.1"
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
