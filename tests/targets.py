"""Test helper: a ``taff target`` in a subprocess of its own, on a free loopback port.

    with running_target() as address:     # "127.0.0.1:PORT"
        ...

Not collected by pytest (not named test_*).
"""

from __future__ import annotations

import contextlib
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def start_target(*args: str) -> tuple[subprocess.Popen, str]:
    """Start ``python -m taff_target --listen 127.0.0.1:0 ARGS``; (process, its address) once it serves."""
    proc = subprocess.Popen([sys.executable, "-m", "taff_target", "--listen", "127.0.0.1:0", *args], cwd=REPO,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30.0
    line = ""
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        m = re.search(r"serving tcp://([\d.]+:\d+)", line)
        if m:
            threading.Thread(target=lambda: proc.stderr.read(), daemon=True).start()  # keep its log flowing
            return proc, m.group(1)
        if proc.poll() is not None:
            break
    proc.kill()
    raise RuntimeError(f"the target did not start: {line!r}")


@contextlib.contextmanager
def running_target(*args: str):
    proc, address = start_target(*args)
    try:
        yield address
    finally:
        proc.kill()
        proc.wait()


class CuttingProxy:
    """A TCP proxy to ``address`` that closes both ends once ``cut_after`` bytes came from the client
    (a target that dies mid-run, at a point that does not depend on timing)."""

    def __init__(self, address: str, cut_after: int):
        host, port = address.rsplit(":", 1)
        self.upstream = (host, int(port))
        self.cut_after = cut_after
        self.server = socket.create_server(("127.0.0.1", 0))
        self.address = f"127.0.0.1:{self.server.getsockname()[1]}"
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self) -> None:
        client, _ = self.server.accept()
        target = socket.create_connection(self.upstream)
        sent = [0]

        def pump(src, dst, count: bool) -> None:
            try:
                while True:
                    data = src.recv(65536)
                    if not data:
                        break
                    if count:
                        sent[0] += len(data)
                        if sent[0] > self.cut_after:
                            break
                    dst.sendall(data)
            except OSError:
                pass
            for s in (client, target):
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                s.close()

        threading.Thread(target=pump, args=(target, client, False), daemon=True).start()
        pump(client, target, True)
