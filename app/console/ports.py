"""The console's and the replay's port: a busy port is an error, 0 asks for any free one.

viser, given a busy port, silently serves on the next free one; a user who opens the port
they asked for would then see another program. `check_port` refuses it before the server
starts, and `check_served` after (another program may take the port in between).
"""

from __future__ import annotations

import socket


def _busy(port: int, host: str, why: str) -> ValueError:
    return ValueError(
        f"--port {port}: cannot serve on {host}:{port} ({why}); give another port "
        "(1-65535), or --port 0 for any free one"
    )


def check_port(host: str, port: int) -> None:
    """ValueError unless `port` (1-65535) is free on `host`; 0 (any free port) passes."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"--port: must be a port 1-65535, or 0 for any free port, got {port!r}")
    if port == 0:
        return
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except OSError as exc:
        raise ValueError(f"--host {host!r}: not an address to serve on ({exc})") from None
    family, _, _, _, address = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server does
        try:
            probe.bind(address)
        except OSError as exc:
            raise _busy(port, host, exc.strerror or str(exc)) from None


def check_served(server, host: str, port: int) -> None:
    """After the viser server started: it serves on `port` (unless 0), else it is stopped
    and ValueError says the port was busy."""
    if port and server.get_port() != port:
        server.stop()
        raise _busy(port, host, "in use by another program")
