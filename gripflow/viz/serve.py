"""Serving a saved Rerun recording to a web viewer: free ports first, localhost by default, nothing left behind.

The ``rerun`` server runs in a process group of its own that dies with gripflow; Ctrl-C stops the
whole group and re-raises ``KeyboardInterrupt`` (the CLI returns 130).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from gripflow.errors import ViewError

__all__ = ["WEB_PORT", "free_port", "serve_command", "serve_recording"]

WEB_PORT = 9090  # the web viewer's HTTP port (gRPC is ``port``)


def free_port(bind: str, port: int) -> int:
    """``port`` when nothing listens on it at ``bind`` (0: a free one); else a :class:`ViewError`."""
    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a server binds: TIME_WAIT counts as free
        try:
            sock.bind((bind, port))
        except OSError as exc:
            raise ViewError(f"port {port} on {bind} is in use or cannot be bound ({exc.strerror}); another viewer "
                            "may hold it: pass --port P (--web-port P for the web page), or 0 to pick a free one"
                            ) from None
        return sock.getsockname()[1]


def serve_command(rrd: str, bind: str, port: int, web_port: int = WEB_PORT) -> list[str]:
    """The ``rerun`` command that serves a saved recording to a web viewer on ``bind`` only."""
    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or "rerun"
    return [exe, rrd, "--serve-web", "--bind", bind, "--port", str(port), "--web-viewer-port", str(web_port)]


def _parent_death_signal():
    """A pre-exec hook that makes the child die with gripflow (Linux ``PR_SET_PDEATHSIG``), or None.

    Resolved here, in the parent: the forked child must not import anything before it execs.
    """
    try:
        import ctypes
        import signal

        prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    sigterm = int(signal.SIGTERM)
    return lambda: prctl(1, sigterm)  # PR_SET_PDEATHSIG


def serve_recording(rrd: str, bind: str, port: int, web_port: int = WEB_PORT) -> str:
    """Serve ``rrd`` until Ctrl-C (``KeyboardInterrupt`` is re-raised after the server is stopped)."""
    cmd = serve_command(rrd, bind, port, web_port)
    with tempfile.TemporaryFile() as log:  # the server's own output, never a pipe nobody drains
        proc = subprocess.Popen(cmd, start_new_session=True, preexec_fn=_parent_death_signal(),
                                stdout=subprocess.DEVNULL, stderr=log)
        try:
            try:
                rc = proc.wait(timeout=2.0)  # a server that cannot start says so at once
            except subprocess.TimeoutExpired:
                rc = None
            url = f"http://{bind}:{web_port}"
            if rc is None:
                print(f"serving {rrd} at {url} (gRPC on port {port}, {bind} only); Ctrl-C stops", flush=True)
                rc = proc.wait()
            if rc != 0:
                log.seek(0)
                err = log.read().decode(errors="replace").strip().splitlines()
                raise ViewError(f"the Rerun viewer server stopped (status {rc}"
                                f"{': ' + err[-1][:200] if err else ''}); nothing is served")
            return url
        finally:
            _stop_group(proc)


def _stop_group(proc) -> None:
    """Stop the server and whatever it started (its own process group): nothing outlives gripflow."""
    import signal

    for sig, wait_s in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            continue
        try:  # the leader is gone; give the rest of its group the same signal's chance
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
