"""The live viewer's HTTP server: the page, its two static files, ``/state`` and ``/graph.svg``.

Read-only and GET-only: nothing received is interpreted beyond the URL path. It binds
to loopback unless told otherwise, since the page shows the robot's task to anyone who
can reach the port.
"""
from __future__ import annotations

import json
import logging
import socket
import threading
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import urlsplit

from .graph import ViewerError, render_svg
from .state import ViewerState

log = logging.getLogger(__name__)

_STATIC = {  # URL path -> (file in static/, content type)
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
    "/viewer.css": ("viewer.css", "text/css; charset=utf-8"),
}
# The page needs nothing from elsewhere; inline SVG may carry style attributes.
_CSP = "default-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:; frame-ancestors 'none'"
_OTHER_METHODS = ("POST", "PUT", "DELETE", "PATCH", "HEAD", "OPTIONS", "TRACE", "CONNECT")


def static_file(name: str) -> bytes:
    """A file shipped in the package's static/ folder."""
    return (resources.files("smach_introspection.viewer") / "static" / name).read_bytes()


class _SvgCache:
    """Renders each structure version once: dot is a process start, and the page may poll."""

    def __init__(self, state: ViewerState, renderer: Callable[[str], str]) -> None:
        self._state = state
        self._renderer = renderer
        self._lock = threading.Lock()  # one render at a time, never two of one version
        self._version = 0
        self._svg: str | None = None
        self._error = ""

    def get(self) -> tuple[int, str | None, str]:
        """(version, svg or None, error message); version 0 means no structure yet."""
        with self._lock:
            version, dot = self._state.dot()
            if version and version != self._version:
                self._svg, self._error = self._render(dot)
                self._version = version
            return self._version, self._svg, self._error

    def _render(self, dot: str) -> tuple[str | None, str]:
        try:
            return self._renderer(dot), ""
        except ViewerError as error:
            log.warning("viewer: cannot render the task graph: %s", error)
            return None, str(error)


class _Handler(BaseHTTPRequestHandler):
    """One request; the ViewerServer is reachable as ``self.server.viewer``."""

    server_version = "smach_introspection-viewer"
    # HTTP/1.0 (the default): a connection per request, so that stop() leaves no
    # keep-alive thread serving on; four loopback connections a second cost nothing.

    def do_GET(self) -> None:  # noqa: N802 (http.server's naming)
        path = urlsplit(self.path).path
        try:
            self._route(path)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the browser went away mid-reply
        except Exception:  # a bug must not kill the connection silently
            log.exception("viewer: error serving %s", path)
            try:
                self._send(HTTPStatus.INTERNAL_SERVER_ERROR, b"internal error\n", "text/plain; charset=utf-8")
            except OSError:
                pass

    def _route(self, path: str) -> None:
        if path in _STATIC:
            name, content_type = _STATIC[path]
            self._send(HTTPStatus.OK, static_file(name), content_type, {"Cache-Control": "no-cache"})
        elif path == "/state":
            body = json.dumps(self.server.viewer.state.snapshot(), allow_nan=False).encode()
            self._send(HTTPStatus.OK, body, "application/json", {"Cache-Control": "no-store"})
        elif path == "/graph.svg":
            self._graph()
        else:
            self._send(HTTPStatus.NOT_FOUND, f"not found: {path}\n".encode(), "text/plain; charset=utf-8")

    def _graph(self) -> None:
        version, svg, error = self.server.viewer.svg_cache.get()
        text = "text/plain; charset=utf-8"
        if version == 0:
            self._send(HTTPStatus.NOT_FOUND, b"no task structure received yet\n", text)
            return
        headers = {"Cache-Control": "no-store", "X-Structure-Version": str(version)}
        if svg is None:
            self._send(HTTPStatus.SERVICE_UNAVAILABLE, f"{error}\n".encode(), text, headers)
        else:
            self._send(HTTPStatus.OK, svg.encode("utf-8"), "image/svg+xml; charset=utf-8", headers)

    def _not_allowed(self) -> None:
        self._send(HTTPStatus.METHOD_NOT_ALLOWED, b"only GET is supported\n", "text/plain; charset=utf-8",
                   {"Allow": "GET"}, body=self.command != "HEAD")

    def _send(self, status: HTTPStatus, data: bytes, content_type: str,
              headers: dict[str, str] | None = None, body: bool = True) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("X-Content-Type-Options", "nosniff")
        self.send_header("Content-Security-Policy", _CSP)
        for name, value in (headers or {}).items():
            self.send_header(name, value)
        self.end_headers()
        if body:
            self.wfile.write(data)

    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 (base signature)
        """To ``logging`` at DEBUG, not stderr: a poll every 250 ms would flood the console."""
        log.debug("viewer %s: " + format, self.address_string(), *args)


for _method in _OTHER_METHODS:
    setattr(_Handler, "do_" + _method, _Handler._not_allowed)


class _Server(ThreadingHTTPServer):
    daemon_threads = True  # a hung browser connection must not keep the process alive


class _Server6(_Server):
    address_family = socket.AF_INET6


class ViewerServer:
    """Serves the live viewer for ``state`` in a daemon thread (``start``/``stop``)."""

    def __init__(self, state: ViewerState, host: str = "127.0.0.1", port: int = 8765,
                 renderer: Callable[[str], str] = render_svg) -> None:
        self.state = state
        self.host = host
        self._port = port
        self.svg_cache = _SvgCache(state, renderer)
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> ViewerServer:
        """Binds (OSError if the port is taken) and serves; port 0 picks a free port."""
        if self._httpd is not None:
            return self
        server_class = _Server6 if ":" in self.host else _Server
        httpd = server_class((self.host, self._port), _Handler)
        httpd.viewer = self  # type: ignore[attr-defined]
        self._httpd = httpd
        self._port = httpd.server_address[1]
        self._thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="viewer-http", daemon=True)
        self._thread.start()
        log.info("viewer: serving %s", self.url)
        return self

    def stop(self) -> None:
        """Stops serving and frees the port; safe to call twice."""
        httpd, self._httpd = self._httpd, None
        if httpd is None:
            return
        httpd.shutdown()
        httpd.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    @property
    def port(self) -> int:
        """The bound port once started (the chosen one if 0 was asked for)."""
        return self._port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def __enter__(self) -> ViewerServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
