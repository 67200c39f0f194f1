"""A scripted OpenAI-compatible chat-completions server on 127.0.0.1 (test double).

Each POST to ``/v1/chat/completions`` pops the next scripted reply: a dict (an assistant
``message``, wrapped into a completion with ``usage``), a callable (request body → such a
message) or an int (an HTTP error status with an OpenAI-style error body). Every request
body is kept in ``requests`` for assertions.
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


def tool_call(name: str, arguments: Any, call_id: str | None = None) -> dict[str, Any]:
    """An assistant message calling one tool (``arguments``: a dict, or a raw string sent as is)."""
    args = arguments if isinstance(arguments, str) else json.dumps(arguments)
    return {"role": "assistant", "content": None,
            "tool_calls": [{"id": call_id or f"call_{name}", "type": "function",
                            "function": {"name": name, "arguments": args}}]}


def answer(type_: str, value: Any, reasoning: str = "scripted") -> dict[str, Any]:
    return tool_call("answer", {"type": type_, "answer": value, "reasoning": reasoning}, "call_answer")


def content(text: str) -> dict[str, Any]:
    return {"role": "assistant", "content": text}


class FakeLLMServer:
    """``with FakeLLMServer([tool_call(...), answer(...)]) as server: server.base_url``."""

    def __init__(self, script: list[dict[str, Any] | int | Callable[[dict[str, Any]], dict[str, Any]]],
                 usage: dict[str, int] | None = None):
        self.script = list(script)
        self.usage = usage or {"prompt_tokens": 100, "completion_tokens": 10, "total_tokens": 110}
        self.requests: list[dict[str, Any]] = []
        self.headers: list[dict[str, str]] = []
        self.paths: list[str] = []
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:  # keep pytest output clean
                pass

            def do_POST(self) -> None:  # noqa: N802 (http.server's naming)
                length = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(length) or b"{}")
                with server._lock:
                    server.requests.append(body)
                    server.headers.append(dict(self.headers))
                    server.paths.append(self.path)
                    reply = server.script.pop(0) if server.script else 500
                if callable(reply):
                    reply = reply(body)
                if isinstance(reply, int):
                    data = json.dumps({"error": {"message": f"scripted failure {reply}"}}).encode()
                    self.send_response(reply)
                else:
                    data = json.dumps({
                        "id": f"chatcmpl-{len(server.requests)}", "object": "chat.completion",
                        "model": body.get("model"),
                        "choices": [{"index": 0, "message": reply,
                                     "finish_reason": "tool_calls" if reply.get("tool_calls") else "stop"}],
                        "usage": server.usage,
                    }).encode()
                    self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self._httpd.server_address[1]}/v1"

    def __enter__(self) -> FakeLLMServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)
