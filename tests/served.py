"""Start `panel serve app` on a free loopback port for a test, and always stop it."""

import contextlib
import os
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def served_app(stdout=subprocess.PIPE, env=None, timeout=60.0):
    """Yield ``{"base", "port", "proc"}`` of a running `panel serve app`; stop its process group afterwards.

    ``stdout`` receives the server's output and log (a file, or a pipe by default).
    """
    port = free_port()
    panel = ROOT / ".venv" / "bin" / "panel"
    # --setup: the server-wide settings before the first request, as scripts/serve.sh starts it (app/main.py)
    cmd = [str(panel) if panel.exists() else "panel", "serve", "app", "--setup", "app/main.py", "--address",
           "127.0.0.1", "--port", str(port), "--allow-websocket-origin", f"127.0.0.1:{port}"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=stdout, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env=env)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout
        while True:
            try:
                with urllib.request.urlopen(base + "/app", timeout=5) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                out = proc.stdout.read() if stdout is subprocess.PIPE and proc.stdout else ""
                raise RuntimeError("panel serve did not answer: " + out)
            time.sleep(0.3)
        yield {"base": base, "port": port, "proc": proc}
    finally:
        stop(proc)


def stop(proc, timeout: float = 10.0) -> None:
    """SIGTERM to the server's process group (the server, its fork server and children), SIGKILL after ``timeout``;
    a group already gone (a test stopped the server itself) is fine."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    try:  # a child the server left behind
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
