"""Live Rerun viewers for a recording: finding the rerun CLI, free ports on 127.0.0.1, and
starting and stopping the native (spawn) or web viewer process."""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import rerun as rr

log = logging.getLogger("tacdexgrasp.recording")


def _rerun_binary() -> str | None:
    """The `rerun` CLI shipped in the rerun-sdk wheel, or on PATH; None if missing."""
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    try:
        import rerun_cli

        here = Path(rerun_cli.__file__).parent
        suffix = ".exe" if sys.platform.startswith("win") else ""
        for cand in (here / "Rerun.app" / "Contents" / "MacOS" / "Rerun", here / f"rerun{suffix}"):
            if cand.exists():
                return str(cand)
    except ImportError:
        pass
    return shutil.which("rerun")


def _free_port(preferred: int) -> int:
    """`preferred` if it is free on 127.0.0.1, else any free port (0 asks for any)."""
    for port in (preferred, 0) if preferred else (0,):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return s.getsockname()[1]
    raise OSError("no free TCP port on 127.0.0.1")


def _wait_for_port(port: int, proc: subprocess.Popen | None, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"the rerun viewer process exited with code {proc.returncode}")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise RuntimeError(f"the rerun viewer did not listen on 127.0.0.1:{port} within {timeout} s")


def _die_with_parent() -> None:
    """Linux, in the viewer's process before exec: get SIGTERM when the thread that started
    it dies (so a killed recorder leaves no viewer behind holding the ports)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def spawn_native(rec: rr.RecordingStream, grpc_port: int, path: Path):
    """Spawn the native viewer for `rec` on a free port near `grpc_port`: (sink, viewer url),
    or None (with a warning that only `path` is written) without a rerun binary or display."""
    binary = _rerun_binary()
    if binary is None or not _has_display():
        why = "no rerun binary" if binary is None else "no display"
        log.warning("live='spawn': %s; recording to %s only", why, path)
        return None
    port = _free_port(grpc_port)
    rr.spawn(port=port, connect=False, executable_path=binary, recording=rec)
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    return rr.GrpcSink(url), url


def start_web_process(binary: str, grpc_port: int, web_port: int) -> subprocess.Popen:
    """Start `rerun --serve-web` on 127.0.0.1 (it dies with this process on Linux)."""
    cmd = [
        binary,
        "--serve-web",
        "--bind",
        "127.0.0.1",
        "--port",
        str(grpc_port),
        "--web-viewer-port",
        str(web_port),
    ]
    return subprocess.Popen(
        cmd,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
    )


def serve_web_in_process(grpc_port: int, web_port: int, proxy: str):
    """Without the rerun CLI: a gRPC server sink on 127.0.0.1 only, and no web viewer.

    rerun's in-process web viewer (`rr.serve_web_viewer`) takes no bind address and listens
    on every interface, so it is not started: any Rerun viewer on this machine can connect
    to the returned address instead (`rerun --connect ADDRESS`, or a web viewer given it as
    ?url=). Returns (sink, the gRPC proxy address). `web_port` is unused.
    """
    log.warning(
        "rerun CLI not found: no web viewer is served (rerun's in-process one would listen on "
        "all interfaces); connect a Rerun viewer to %s",
        proxy,
    )
    sink = getattr(rr, "RelayServerSink", None) or rr.GrpcServerSink  # renamed in rerun 0.47
    return sink(bind_ip="127.0.0.1", port=grpc_port), proxy


def web_viewer_url(web_port: int, proxy: str) -> str:
    """The web viewer's address, connected to the gRPC `proxy`."""
    from urllib.parse import quote

    return f"http://127.0.0.1:{web_port}/?url={quote(proxy, safe='')}"


def stop_process(proc: subprocess.Popen) -> None:
    """Terminate a viewer process (kill it if it does not exit within 5 s)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
