"""A private redis-server: for tests, benchmarks and launch files that must not depend on
(or disturb) a system-wide Redis.

By default it listens only on a unix socket in a fresh temporary directory (``port 0``:
no TCP at all); with ``tcp=True`` only on 127.0.0.1. Nothing is saved (``save ''``,
``appendonly no``) unless ``persistent=True``, which keeps an append-only file in its
directory so that a ``kill()`` then ``start()`` gets the data back.

Run as a program it serves until SIGINT/SIGTERM and prints its URL first, for a launch
file: ``python -m smach_introspection.buffer [--dir D] [--tcp [--port N]] [--persistent]``.
"""
from __future__ import annotations

import argparse
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from collections.abc import Sequence
from pathlib import Path

log = logging.getLogger(__name__)

_SOCKET_NAME = "redis.sock"
_MAX_SOCKET_PATH = 100  # sun_path is 108 bytes on Linux; keep a margin


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop_process(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class RedisServer:
    """One redis-server subprocess on a private socket (or loopback port).

    ``url`` is what ``SampleBuffer`` takes. ``kill()`` (SIGKILL, as a crash) and
    ``start()`` again reuse the same socket or port and directory, so clients reconnect
    to the same address. Use as a context manager, or call ``close()``.
    """

    def __init__(self, directory: str | os.PathLike[str] | None = None, *, tcp: bool = False,
                 port: int | None = None, persistent: bool = False,
                 executable: str = "redis-server", args: Sequence[str] = (),
                 start: bool = True, timeout: float = 10.0) -> None:
        found = shutil.which(executable)
        if found is None:
            raise FileNotFoundError(
                f"{executable} not found: install Debian's redis-server (`make setup` does)")
        self.executable = found
        self._owns_dir = directory is None
        self.directory = Path(tempfile.mkdtemp(prefix="si-redis-") if directory is None
                              else directory).resolve()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.tcp = tcp or port is not None
        self.port = (port or _free_port()) if self.tcp else None
        self.socket_path = None if self.tcp else self.directory / _SOCKET_NAME
        if self.socket_path is not None and len(os.fsencode(self.socket_path)) > _MAX_SOCKET_PATH:
            raise ValueError(f"socket path {self.socket_path} is too long for a unix socket; "
                             f"use a shorter directory")
        self.persistent = persistent
        self.extra_args = tuple(args)
        self.timeout = timeout
        self.log_path = self.directory / "redis.log"
        self.proc: subprocess.Popen | None = None
        self._finalizer: weakref.finalize | None = None
        if start:
            self.start()

    @property
    def url(self) -> str:
        if self.tcp:
            return f"redis://127.0.0.1:{self.port}/0"
        return f"unix://{self.socket_path}"

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.running else None

    def command(self) -> list[str]:
        cmd = [self.executable, "--daemonize", "no", "--dir", str(self.directory),
               "--logfile", str(self.log_path), "--save", "", "--protected-mode", "yes"]
        if self.tcp:
            cmd += ["--port", str(self.port), "--bind", "127.0.0.1"]
        else:
            cmd += ["--port", "0", "--unixsocket", str(self.socket_path), "--unixsocketperm", "700"]
        if self.persistent:  # every acknowledged write reaches the file before the reply
            cmd += ["--appendonly", "yes", "--appendfsync", "always"]
        else:
            cmd += ["--appendonly", "no"]
        return cmd + list(self.extra_args)

    def start(self) -> RedisServer:
        """Start (or restart after ``kill``/``stop``) and wait until it answers PING."""
        if self.running:
            return self
        with open(self.directory / "redis.stderr", "ab") as stderr:
            self.proc = subprocess.Popen(self.command(), stdin=subprocess.DEVNULL,
                                         stdout=subprocess.DEVNULL, stderr=stderr)
        self._finalizer = weakref.finalize(self, _stop_process, self.proc)
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                break
            if self.ping():
                log.debug("redis-server %d serving %s", self.proc.pid, self.url)
                return self
            time.sleep(0.01)
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        stderr = (self.directory / "redis.stderr").read_text(errors="replace")[-2000:]
        tail = self.log_path.read_text(errors="replace")[-2000:] if self.log_path.exists() else ""
        raise RuntimeError(f"redis-server did not answer on {self.url} within {self.timeout} s "
                           f"(exit {self.proc.returncode}); {stderr}"
                           f"log {self.log_path}:\n{tail}")

    def ping(self, timeout: float = 0.5) -> bool:
        """True if the server answers PING now (False while loading or down)."""
        family = socket.AF_INET if self.tcp else socket.AF_UNIX
        address = ("127.0.0.1", self.port) if self.tcp else str(self.socket_path)
        try:
            with socket.socket(family, socket.SOCK_STREAM) as s:
                s.settimeout(timeout)
                s.connect(address)
                s.sendall(b"*1\r\n$4\r\nPING\r\n")
                return s.recv(64).startswith(b"+PONG")
        except OSError:
            return False

    def kill(self) -> None:
        """SIGKILL, as a crash would: no shutdown, clients see the connection drop."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def stop(self, timeout: float = 5.0) -> None:
        """SIGTERM (a clean shutdown), then SIGKILL after ``timeout``."""
        if self.proc is not None:
            _stop_process(self.proc, timeout)

    def restart(self) -> RedisServer:
        self.stop()
        return self.start()

    def close(self) -> None:
        """Stop the server and remove the directory it created."""
        self.stop()
        if self._finalizer is not None:
            self._finalizer.detach()
        if self._owns_dir:
            shutil.rmtree(self.directory, ignore_errors=True)

    def __enter__(self) -> RedisServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RedisServer({self.url}, pid={self.pid})"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Run a private redis-server until SIGINT/SIGTERM.")
    parser.add_argument("--dir", default=None, help="its directory (default: a new temp dir)")
    parser.add_argument("--tcp", action="store_true", help="listen on 127.0.0.1, not a socket")
    parser.add_argument("--port", type=int, default=None, help="TCP port (implies --tcp)")
    parser.add_argument("--persistent", action="store_true", help="keep an append-only file")
    args = parser.parse_args(argv)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    with RedisServer(args.dir, tcp=args.tcp, port=args.port, persistent=args.persistent) as server:
        print(server.url, flush=True)
        while not stop.wait(0.5):
            if not server.running:
                print(f"redis-server exited ({server.proc.returncode})", file=sys.stderr)
                return 1
    return 0
