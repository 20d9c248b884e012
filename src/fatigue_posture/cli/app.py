"""``fatigue-posture app``: the what-if app in the browser (:mod:`fatigue_posture.app`) until Ctrl-C.

Another ``--host`` than this machine's is warned about; the port is checked free before anything is built (a
busy port: one line, exit 2). This module imports only the standard library at start-up.
"""

from __future__ import annotations

import argparse
from typing import Any

from ..errors import EXIT_OK, InputError
from .output import Console, ctrl_c_ends

__all__ = ["add_app_parser", "cmd_app"]


def add_app_parser(sub: Any, common: argparse.ArgumentParser) -> None:
    """The ``app`` subcommand's options."""
    from ..app import DEFAULT_PORT

    a = sub.add_parser("app", parents=[common], help="the interactive what-if app in the browser (box, wrist, subject, task)",
                       description="Serve the what-if app: set the box, the wrist, the subject, the fatigue model and the task"
                       " (hold, work–rest, switching postures, lift) and see the optimal posture, the endurance and the"
                       " fatigue curves re-solved on every change; a JSON API under /api (docs/guide/app.md).")
    a.add_argument("--host", default="127.0.0.1", help="address to serve on (default: 127.0.0.1, this machine only)")
    a.add_argument("--port", type=int, default=DEFAULT_PORT, metavar="N", help=f"TCP port, 1 … 65535 (default: {DEFAULT_PORT})")
    a.add_argument("--open", action="store_true", help="open the page in the default web browser")
    a.set_defaults(func="app:cmd_app")


def _check_port(host: str, port: int) -> None:
    """``--port`` in 1 … 65535, ``--host`` an address of this machine, and the port free there (bound, then released)."""
    import socket

    if not 1 <= port <= 65535:
        raise InputError(f"--port must be in 1 … 65535, got {port}")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise InputError(f"--host {host!r} is not an address of this machine ({exc.strerror})") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as exc:
            raise InputError(f"cannot serve on {host}:{port}: {exc.strerror} (choose another --port)") from None


def cmd_app(args: argparse.Namespace) -> int:
    """Serve the what-if app until Ctrl-C (exit 0)."""
    from ..app import require_web, serve
    from ..views.server import LOOPBACK_HOSTS

    con = Console(args)
    require_web()
    _check_port(args.host, args.port)
    if args.host not in LOOPBACK_HOSTS:
        con.warn(f"--host {args.host}: the app is reachable from other machines on the network")
    url = f"http://{'localhost' if args.host in LOOPBACK_HOSTS else args.host}:{args.port}/"
    con.result(f"fatigue-posture app: {url}  (Ctrl-C to stop)")
    if args.open:
        import webbrowser

        webbrowser.open(url)
    with ctrl_c_ends():  # a signal is re-raised: exit 128 + N
        serve(args.host, args.port)
    con.log("stopped")
    return EXIT_OK
