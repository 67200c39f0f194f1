"""A running server's memory, as the agent loop and the CLI use it (``--server URL``).

It talks to the plain HTTP JSON transport (``daaam serve RUN --transport rest``). The
toolbox it hands the agent behaves as the local one: arguments the agent's schemas do not
name are dropped (models add some), and the question's time goes with every call as
``at_s`` (clamped to the end of the recording, as cutting a graph past its end keeps it whole).
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from collections.abc import Mapping
from typing import Any
from urllib.parse import quote

from daaam_cli.errors import EndpointError, InputError


class RemoteMemory:
    """The memory served at ``url`` (e.g. ``http://127.0.0.1:8765``)."""

    def __init__(self, url: str, timeout_s: float = 60.0) -> None:
        self.url = url.rstrip("/")
        self.timeout_s = timeout_s
        health = self._request("GET", "/health")
        self.scene_graph = health.get("scene_graph")
        self._end_s: float | None = None

    def _request(self, method: str, path: str, body: Any = None) -> Any:
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.url + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=self.timeout_s) as resp:
                return json.loads(resp.read() or b"{}")
        except urllib.error.HTTPError as exc:
            try:
                message = json.loads(exc.read() or b"{}").get("error") or exc.reason
            except (json.JSONDecodeError, AttributeError):
                message = exc.reason
            if exc.code in (400, 404):
                raise InputError(str(message)) from None
            raise EndpointError(f"the server at {self.url} answered {exc.code}: {message}") from None
        except (urllib.error.URLError, OSError) as exc:
            reason = getattr(exc, "reason", exc)
            raise EndpointError(f"no daaam server at {self.url} ({reason}); start one with "
                                "`daaam serve RUN --transport rest --port P`") from None

    def call(self, name: str, args: Mapping[str, Any]) -> Any:
        """Run tool ``name`` on the server; its bad-input answers raise :class:`InputError`."""
        return self._request("POST", f"/tools/{quote(name)}", dict(args))["result"]

    def summary(self) -> dict[str, Any]:
        return self._request("GET", "/summary")

    def prompt_context(self, at_s: float | None) -> tuple[float, list[float] | None]:
        ctx = self._request("GET", "/context" + ("" if at_s is None else f"?at_s={at_s!r}"))
        return float(ctx["now_s"]), ctx.get("position_xyz")

    @property
    def time_origin_ns(self) -> int:
        """The recording's time origin (Unix ns), as :attr:`SceneGraph.time_origin_ns`."""
        return int(self.summary()["time_origin_ns"])

    def end_s(self) -> float:
        if self._end_s is None:
            self._end_s = float(self.summary()["time_span_s"][1])
        return self._end_s

    def toolbox(self, at_s: float | None, cfg: Any = None) -> _RemoteToolBox:
        """What the agent calls its tools through, cut to ``at_s`` (None: the whole memory)."""
        return _RemoteToolBox(self, None if at_s is None else min(max(at_s, 0.0), self.end_s()), cfg)


class _RemoteToolBox:
    def __init__(self, memory: RemoteMemory, at_s: float | None, cfg: Any) -> None:
        from daaam_cli.query.agent import tool_schemas

        self.memory = memory
        self.at_s = at_s
        self.known = {t["function"]["name"]: set(t["function"]["parameters"]["properties"])
                      for t in tool_schemas(cfg)}
        # the client's defaults, not the server's config (the local toolbox uses the caller's too)
        self.defaults: dict[str, dict[str, Any]] = {} if cfg is None else {
            "semantic_search": {"top_k": cfg.top_k}, "objects_in_region": {"top_k": cfg.top_k},
            "fragments_in_radius": {"radius": cfg.radius_m}, "agent_trajectory": {"num_poses": cfg.trajectory_poses}}

    def run(self, name: str, args: Mapping[str, Any]) -> Any:
        if name not in self.known:
            raise InputError(f"unknown tool '{name}'; the tools are: {', '.join(self.known)}, answer")
        sent = {**self.defaults.get(name, {}),
                **{k: v for k, v in args.items() if k in self.known[name] and v is not None}}
        if self.at_s is not None:
            sent["at_s"] = self.at_s
        return self.memory.call(name, sent)
