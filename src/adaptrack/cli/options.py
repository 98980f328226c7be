"""The options that ``adaptrack run`` and ``check`` share, and their checks before a run.

Every check here runs before anything is simulated or written: an empty ``--out`` (``Path("")``
is the current folder), a ``--speed`` or ``--viz-timeout`` that is not a finite positive number,
a ``--viz-host`` that is not an address (with a warning when it is not a loopback one: meshcat
has no authentication), an ``--html`` path that is a folder, lies in a missing one or names anything but a
regular file or a new path (a device, a FIFO, a symbolic link), and the
robot's meshes when a viewer or ``--html`` needs them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from adaptrack.errors import AdaptrackError

__all__ = ["add_run_options", "check_run_options"]


def _path_argument(text: str) -> Path:
    if not text.strip():  # Path("") is ".": an empty --out would write into the current folder
        raise argparse.ArgumentTypeError("must not be empty")
    return Path(text)


def _finite_positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return value


def _thread_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``run``; ``check`` takes them too and validates them the same way."""
    parser.add_argument("--out", type=_path_argument, default=None, help="output folder (overrides outputs.folder)")
    parser.add_argument(
        "--plots", action="store_true", help="also write the PNG figures (every one unless outputs.plots lists some)"
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots and report.html")
    parser.add_argument("--no-report", action="store_true", help="skip report.html (outputs.report: false in YAML)")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a field, e.g. --set payloads.0.mass=3.5 (repeatable)",
    )
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    parser.add_argument(
        "--threads",
        type=_thread_count,
        default=None,
        metavar="N",
        help="run the controllers' simulations side by side on N threads (default: the usable "
        "cores, at most one per controller; 1: one after another)",
    )
    viz = parser.add_argument_group("viewer")
    viz.add_argument("--viz", action="store_true", help="play the run in meshcat (browser tab)")
    viz.add_argument(
        "--viz-host",
        default="127.0.0.1",
        help="meshcat server address (default 127.0.0.1; any other address is reachable from the network)",
    )
    viz.add_argument("--no-browser", action="store_true", help="do not open a browser tab")
    viz.add_argument("--speed", type=_finite_positive, default=1.0, help="playback speed factor (default 1)")
    viz.add_argument(
        "--viz-timeout", type=_finite_positive, default=None, help="close the viewer after this many seconds"
    )
    viz.add_argument("--html", type=_path_argument, default=None, help="write a self-contained offline HTML animation")


def _looks_like_host(text: str) -> bool:
    """An IP address, or a host name of letters, digits and hyphens (RFC 1123): no DNS query."""
    import ipaddress
    import re

    try:
        ipaddress.ip_address(text)
        return True
    except ValueError:
        pass
    label = r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)"
    return len(text) <= 253 and re.fullmatch(rf"{label}(\.{label})*\.?", text) is not None


def check_run_options(args, prepared) -> list[str]:
    """Check the options of ``run`` that the scenario does not cover; returns warnings.

    Raises:
        AdaptrackError: A ``--viz-host`` that does not resolve, an ``--html`` path that is a
            folder or has no parent folder, meshes of the robot that cannot be loaded.
    """
    import ipaddress
    import socket

    messages = []
    if args.viz:
        host = args.viz_host
        if not _looks_like_host(host):
            raise AdaptrackError(f"--viz-host {host!r}: not an IP address or host name")
        try:
            infos = socket.getaddrinfo(host, None, type=socket.SOCK_STREAM)
        except (socket.gaierror, UnicodeError, ValueError) as exc:
            raise AdaptrackError(f"--viz-host {host!r}: not an address or resolvable host name ({exc})") from None
        addresses = {str(info[4][0]) for info in infos}  # the host of an IPv4 / IPv6 address
        if not all(ipaddress.ip_address(a.split("%")[0]).is_loopback for a in addresses):
            messages.append(
                f"--viz-host {host}: the viewer is reachable from other machines (not a loopback address); "
                f"meshcat has no authentication"
            )
    if args.html is not None:
        html = Path(args.html).expanduser()
        from adaptrack.io.paths import check_output_file, path_length_problem

        problem = path_length_problem(html)
        if problem:
            raise AdaptrackError(f"--html {html}: {problem}")
        if html.is_dir():
            raise AdaptrackError(f"--html {html}: is a folder; give a file name (e.g. {html / 'run.html'})")
        if not html.parent.is_dir():
            raise AdaptrackError(f"--html {html}: folder {html.parent} does not exist")
        check_output_file(html, "--html")  # a device, a FIFO, a symbolic link: never replaced
    if args.viz or args.html is not None:
        from adaptrack.viz.meshes import announce_mesh_load

        announce_mesh_load(prepared.robot)  # (one line when it takes a second or more)
        prepared.robot.visual_model  # noqa: B018 - loads the meshes now: a missing one fails before the run
    return messages
