"""Plain HTTP JSON for scripts (``daaam serve RUN --transport rest``), on the standard library.

- ``GET /health``: ``{"status": "ok", "objects": N, "scene_graph": path, "reloads": n, "reload_error": …}``
- ``GET /tools``: the tools' schemas (``{"tools": [{"name", "description", "input_schema"}]}``)
- ``GET /summary``: the graph at a glance (the MCP summary resource)
- ``GET /context?at_s=T``: the current time and the robot's position the agent's prompt states
- ``POST /tools/<name>`` with a JSON object of arguments: ``{"result": …}``; bad input is
  ``400 {"error": "…"}``, an unknown tool ``404 {"error": "…"}``.

Requests are served on threads; every tool call goes through :meth:`LiveMemory.call`.
"""

from __future__ import annotations

import json
import logging
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import parse_qs, urlsplit

from daaam_cli.artifacts.atomic import json_default
from daaam_cli.errors import DaaamError, InputError
from daaam_cli.serve.memory import LiveMemory

log = logging.getLogger(__name__)
MAX_BODY_BYTES = 1 << 20


def tool_list(memory: LiveMemory) -> list[dict[str, Any]]:
    return [{"name": t["function"]["name"], "description": t["function"]["description"],
             "input_schema": t["function"]["parameters"]} for t in memory.tool_schemas()]


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the base class's name
        log.debug("%s %s", self.address_string(), format % args)

    def _send(self, status: int, body: Any) -> None:
        data = json.dumps(body, default=json_default).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        memory = self.server.memory
        url = urlsplit(self.path)
        try:
            if url.path == "/health":
                memory.maybe_reload()
                snap = memory.snapshot
                self._send(200, {"status": "ok", "objects": len(snap.graph.objects), "scene_graph": str(memory.path),
                                 "reloads": memory.reloads, "reload_error": memory.reload_error})
            elif url.path == "/tools":
                self._send(200, {"tools": tool_list(memory)})
            elif url.path == "/summary":
                self._send(200, memory.summary())
            elif url.path == "/context":
                raw = parse_qs(url.query).get("at_s", [None])[0]
                try:
                    at = None if raw in (None, "") else float(raw)
                except ValueError:
                    raise InputError(f"at_s must be a number, found {raw!r}") from None
                self._send(200, memory.context(at))
            else:
                self._send(404, {"error": f"no such endpoint {url.path!r}; try /health, /tools, /summary, "
                                          "/context or POST /tools/<name>"})
        except DaaamError as exc:
            self._send(400, {"error": str(exc)})

    def do_POST(self) -> None:  # noqa: N802
        memory = self.server.memory
        url = urlsplit(self.path)
        if not url.path.startswith("/tools/"):
            self._send(404, {"error": f"no such endpoint {url.path!r}; tools are called with POST /tools/<name>"})
            return
        name = url.path[len("/tools/"):]
        length = int(self.headers.get("Content-Length") or 0)
        if length > MAX_BODY_BYTES:
            self._send(413, {"error": f"request body over {MAX_BODY_BYTES} bytes"})
            return
        raw = self.rfile.read(length) if length else b""
        try:
            args = json.loads(raw) if raw.strip() else {}
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            self._send(400, {"error": f"the request body is not JSON: {exc}"})
            return
        if name not in memory.tool_names:
            self._send(404, {"error": f"unknown tool '{name}'; the tools are: " + ", ".join(memory.tool_names)})
            return
        try:
            self._send(200, {"result": memory.call(name, args)})
        except DaaamError as exc:
            self._send(400, {"error": str(exc)})
        except Exception as exc:  # noqa: BLE001 - a bug answers 500 and the server keeps serving
            log.exception("tool %s failed", name)
            self._send(500, {"error": f"internal error in '{name}': {type(exc).__name__}: {exc}"})


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], memory: LiveMemory) -> None:
        super().__init__(address, _Handler)
        self.memory = memory


def make_rest_server(memory: LiveMemory, host: str = "127.0.0.1", port: int = 8765) -> _Server:
    """A bound (not yet serving) server; ``server.server_address`` has the port (0: any free one)."""
    try:
        return _Server((host, port), memory)
    except OSError as exc:
        raise InputError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None


def serve_rest_in_thread(memory: LiveMemory, host: str = "127.0.0.1", port: int = 0) -> tuple[_Server, str]:
    """Serve on a background thread (tests, notebooks); returns (server, base URL). Stop with
    ``server.shutdown()``."""
    server = make_rest_server(memory, host, port)
    threading.Thread(target=server.serve_forever, name="daaam-rest", daemon=True).start()
    h, p = server.server_address[:2]
    return server, f"http://{h}:{p}"
