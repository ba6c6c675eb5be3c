"""The console serves only its own pages: every HTTP request and WebSocket upgrade must name
the console itself in `Host` (against DNS rebinding) and, when it has one, in `Origin`
(against cross-site WebSocket hijacking: a page on another site that the operator opens
must not drive the hand). Anything else gets 403 and no WebSocket.

Accepted `Host` values are host:port of the console, where host is the address the request
came in on, a loopback name (localhost, 127.0.0.1, [::1]) when served on loopback or on
every address, or this machine's host name when served on every address; `--allow-origin
http://NAME:PORT` adds an origin (and its host:port) for a deliberate remote set-up (a
reverse proxy, a name in the lab's DNS). A WebSocket without `Origin` (no browser sends
one without it: scripts, the tests' headless viewer) is judged by its Host alone.

viser has no option for this; `guarded_viser_server` wraps the `process_request` hook that
viser hands to websockets' server (for the page and the WebSocket alike) while the server is
created, and refuses to serve when that hook was not reached.
"""

from __future__ import annotations

import http
import inspect
import ipaddress
import logging
import socket
import threading
from urllib.parse import urlsplit

log = logging.getLogger("tacdexgrasp.console")

LOOPBACK_NAMES: tuple[str, ...] = ("localhost", "127.0.0.1", "[::1]")
WILDCARDS: tuple[str, ...] = ("0.0.0.0", "::", "")

WARNINGS = 10
"""Refused requests logged one by one; later ones are only counted (`refused`)."""


def parse_origin(text: str) -> str:
    """An `--allow-origin` value as a browser sends it (`http://name:port`, lower case, no
    default port); ValueError names what is valid."""
    parts = urlsplit(text.strip())
    try:
        port = parts.port
    except ValueError:
        port = -1
    ok = parts.scheme in ("http", "https") and bool(parts.hostname) and port != -1
    ok = ok and parts.path in ("", "/") and not (parts.query or parts.fragment)
    if not ok or parts.username or parts.password:
        raise ValueError(
            f"--allow-origin {text!r} is not an origin like http://lab-pc.local:8080 "
            "(scheme http or https, host, optional port; nothing else)"
        )
    host = _bracket(parts.hostname.lower())
    default = {"http": 80, "https": 443}[parts.scheme]
    return f"{parts.scheme}://{host}" if port in (None, default) else f"{parts.scheme}://{host}:{port}"


def _bracket(host: str) -> str:
    try:
        return f"[{host}]" if ipaddress.ip_address(host).version == 6 else host
    except ValueError:
        return host


class OriginPolicy:
    """What the console accepts (module doc). host: the address it serves on; allow: extra
    origins (`parse_origin` values)."""

    def __init__(self, host: str, allow: tuple[str, ...] = ()):
        self.host = host
        self.allow = tuple(parse_origin(o) for o in allow)
        names: set[str] = set()
        if host in WILDCARDS or host in ("localhost", "127.0.0.1", "::1"):
            names.update(LOOPBACK_NAMES)
        if host in WILDCARDS:
            names.update({socket.gethostname().lower(), socket.getfqdn().lower()})
        elif host:
            names.add(_bracket(host.lower()))
        self.names = frozenset(names)

    def hosts(self, port: int, local_address: str | None = None) -> set[str]:
        """The Host values accepted for a request that came in on `local_address`:`port`."""
        names = set(self.names)
        if local_address:
            names.add(_bracket(local_address.lower()))
        hosts = {f"{n}:{port}" for n in names}
        if port == 80:
            hosts |= names
        hosts |= {urlsplit(o).netloc for o in self.allow}
        return hosts

    def refusal(self, headers, port: int, local_address: str | None = None) -> str | None:
        """Why a request with these headers is refused, or None when it is accepted."""
        hosts = self.hosts(port, local_address)
        host_values, origins = _values(headers, "Host"), _values(headers, "Origin")
        if len(host_values) != 1 or len(origins) > 1:
            return "a request must carry one Host header and at most one Origin header"
        host = host_values[0].strip().lower()
        if host not in hosts:
            return f"Host {host!r:.80} is not this console"
        if not origins:
            return None
        origin = origins[0].strip().lower()
        own = {f"{scheme}://{h}" for h in hosts for scheme in ("http", "https")}
        if origin not in own and origin not in self.allow:
            return f"Origin {origin!r:.80} is not this console (see --allow-origin)"
        return None


def _values(headers, name: str) -> list[str]:
    """Every value of a header (websockets' Headers, or a plain mapping in the tests)."""
    if hasattr(headers, "get_all"):
        return list(headers.get_all(name))
    value = headers.get(name)
    return [] if value is None else [value]


def guard(policy: OriginPolicy, inner=None):
    """A websockets `process_request` that refuses (403) what `policy` refuses, then runs
    `inner` (viser's page server) for what it accepts."""

    async def process_request(connection, request):
        local = connection.local_address
        why = policy.refusal(request.headers, int(local[1]), str(local[0]))
        if why is not None:
            process_request.refused += 1
            if process_request.refused <= WARNINGS:  # a flood does not flood the log
                log.warning("console refused a request for %s: %s", request.path[:80], why)
            return connection.respond(http.HTTPStatus.FORBIDDEN, f"403 Forbidden: {why}\n")
        result = inner(connection, request) if inner is not None else None
        return await result if inspect.isawaitable(result) else result

    process_request.refused = 0
    return process_request


_PATCH = threading.Lock()


def guarded_viser_server(policy: OriginPolicy, **kwargs):
    """A `viser.ViserServer(**kwargs)` whose page and WebSocket requests pass `policy`
    (module doc). RuntimeError when the installed viser did not use the hook."""
    import viser
    import websockets.asyncio.server as ws_server

    installed = []
    with _PATCH:
        original = ws_server.serve

        def serve(*args, process_request=None, **options):
            checker = guard(policy, process_request)
            installed.append(checker)
            return original(*args, process_request=checker, **options)

        ws_server.serve = serve
        try:
            server = viser.ViserServer(**kwargs)
        finally:
            ws_server.serve = original
    if not installed:
        server.stop()
        raise RuntimeError(
            "the installed viser does not create its server through websockets' serve(): "
            "the console cannot check Host and Origin, so it does not serve"
        )
    server.origin_guard = installed[-1]
    return server
