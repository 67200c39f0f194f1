"""A small OpenAI-compatible chat server on 127.0.0.1 for tests (standard library only).

It checks requests the way a real server would reject them — JSON body, ``model``,
``messages`` of role/content, ``image_url`` parts that are base64 PNG data URLs — and
answers with a ``chat.completion`` object. Behaviour is scripted per test:

* ``server.reply = callable(request_json, images) -> str`` makes the assistant text
  (``images``: decoded PIL images of the request, in order);
* ``server.fail_next = [500, 500]`` answers the next requests with those HTTP statuses;
* ``server.delay_s`` sleeps before answering (timeouts);
* ``server.raw_reply = b"..."`` answers that body verbatim (invalid JSON);
* ``server.tool_reply = callable(request_json) -> message dict`` for tool-calling agents.

Every accepted request is kept in ``server.requests`` (its images in ``server.images``, its
headers in ``server.headers``); every rejection in ``server.errors``.

    with FakeOpenAIServer(expect_model="m") as server:
        url = server.base_url          # http://127.0.0.1:PORT
"""

from __future__ import annotations

import base64
import io
import json
import re
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

DATA_URL = re.compile(r"^data:image/(png|jpe?g);base64,(.+)$", re.S)


class RequestError(ValueError):
    """A request a real server would refuse (answered with HTTP 400)."""


def decode_images(payload: dict[str, Any]) -> list[Any]:
    """Validate ``payload`` as a chat-completions request; return its images as PIL images."""
    from PIL import Image

    if not isinstance(payload.get("model"), str) or not payload["model"]:
        raise RequestError("'model' must be a non-empty string")
    messages = payload.get("messages")
    if not isinstance(messages, list) or not messages:
        raise RequestError("'messages' must be a non-empty list")
    images = []
    for msg in messages:
        if not isinstance(msg, dict) or msg.get("role") not in ("system", "user", "assistant", "tool"):
            raise RequestError(f"bad message {str(msg)[:80]}")
        content = msg.get("content")
        if content is None and msg.get("role") == "assistant":
            continue
        if isinstance(content, str):
            continue
        if not isinstance(content, list):
            raise RequestError("message content must be a string or a list of parts")
        for part in content:
            kind = part.get("type") if isinstance(part, dict) else None
            if kind == "text":
                if not isinstance(part.get("text"), str):
                    raise RequestError("text part without text")
            elif kind == "image_url":
                url = (part.get("image_url") or {}).get("url", "")
                m = DATA_URL.match(url)
                if not m:
                    raise RequestError("image_url must be a base64 data URL")
                try:
                    img = Image.open(io.BytesIO(base64.b64decode(m.group(2), validate=True)))
                    img.load()
                except Exception as exc:  # noqa: BLE001 - any decode failure is a bad request
                    raise RequestError(f"image does not decode: {exc}") from None
                images.append(img)
            else:
                raise RequestError(f"unknown content part type {kind!r}")
    return images


class FakeOpenAIServer:
    """Threaded HTTP server speaking ``POST /chat/completions`` (also under ``/v1``)."""

    def __init__(self, expect_model: str | None = None,
                 reply: Callable[[dict[str, Any], list[Any]], str] | None = None) -> None:
        self.expect_model = expect_model
        self.reply = reply or (lambda payload, images: f"described {len(images)} image(s)")
        self.tool_reply: Callable[[dict[str, Any]], dict[str, Any]] | None = None
        self.fail_next: list[int] = []
        self.delay_s = 0.0
        self.raw_reply: bytes | None = None
        self.requests: list[dict[str, Any]] = []
        self.images: list[list[Any]] = []
        self.headers: list[dict[str, str]] = []
        self.errors: list[str] = []
        self.lock = threading.Lock()
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        assert self._httpd is not None
        return int(self._httpd.server_address[1])

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> FakeOpenAIServer:
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:  # quiet
                pass

            def _send(self, status: int, body: bytes, ctype: str = "application/json") -> None:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                try:
                    self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def do_POST(self) -> None:  # noqa: N802 - http.server API
                if self.path.rstrip("/") not in ("/chat/completions", "/v1/chat/completions"):
                    self._send(404, json.dumps({"error": f"no route {self.path}"}).encode())
                    return
                length = int(self.headers.get("Content-Length", "0"))
                raw = self.rfile.read(length)
                with server.lock:
                    status = server.fail_next.pop(0) if server.fail_next else None
                if server.delay_s:
                    time.sleep(server.delay_s)
                if status is not None:
                    self._send(status, json.dumps({"error": f"scripted failure {status}"}).encode())
                    return
                try:
                    payload = json.loads(raw)
                    images = decode_images(payload)
                    if server.expect_model and payload["model"] != server.expect_model:
                        raise RequestError(f"model {payload['model']!r} is not served here")
                except (json.JSONDecodeError, RequestError) as exc:
                    with server.lock:
                        server.errors.append(str(exc))
                    self._send(400, json.dumps({"error": str(exc)}).encode())
                    return
                with server.lock:
                    server.requests.append(payload)
                    server.images.append(images)
                    server.headers.append(dict(self.headers.items()))
                if server.raw_reply is not None:
                    self._send(200, server.raw_reply)
                    return
                if server.tool_reply is not None:
                    message = server.tool_reply(payload)
                else:
                    message = {"role": "assistant", "content": server.reply(payload, images)}
                answer = {
                    "id": f"chatcmpl-{len(server.requests)}",
                    "object": "chat.completion",
                    "created": int(time.time()),
                    "model": payload["model"],
                    "choices": [{"index": 0, "message": message,
                                 "finish_reason": "tool_calls" if message.get("tool_calls") else "stop"}],
                    "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
                }
                self._send(200, json.dumps(answer).encode())

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="fake-openai", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None

    def __enter__(self) -> FakeOpenAIServer:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on (bound and released)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
