"""The memory a server holds: one scene graph, its feature index and the query embedder,
loaded once and swapped whole when the run's ``scene_graph.json`` is replaced.

Every transport (:mod:`daaam_cli.serve.mcp_server`, :mod:`daaam_cli.serve.rest`) calls
:meth:`LiveMemory.call`, which runs the same tool functions as the CLI and the agent
(:class:`daaam_cli.query.agent.ToolBox` over :mod:`daaam_cli.query.tools`).

Reload: before each call the file's (mtime, size, inode) is compared with the loaded one's;
when it changed the new graph is loaded and checked *outside* the lock, then swapped in as
one snapshot. A call always sees one whole graph, never a mix. A reload that fails (a
half-written file from a writer that does not replace atomically, a graph made with another
text model) keeps the old graph, logs why once per file version, and is reported by
``/health`` and the summary resource.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.errors import DaaamError

log = logging.getLogger(__name__)
CACHE_SIZE = 4096


def _stamp(path: Path) -> tuple[int, int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size, st.st_ino)


@dataclass(frozen=True)
class Snapshot:
    """One loaded graph with everything derived from it (immutable once built)."""

    graph: SceneGraph
    toolbox: Any  # a ToolBox over ``graph`` taking at_s per call
    stamp: tuple[int, int, int] | None
    loaded_at: float  # time.time()


class LiveMemory:
    """The scene graph of ``run`` (a run folder or a scene_graph.json) served to agents."""

    def __init__(self, run: Path, cfg: Any, *, check_interval_s: float = 0.0) -> None:
        from daaam_cli.artifacts.scene_graph_io import scene_graph_path

        self.run = Path(run)
        self.path = scene_graph_path(self.run)
        self.cfg = cfg
        self.check_interval_s = check_interval_s
        self._lock = threading.Lock()  # guards the swap and the reload bookkeeping
        self._reload_lock = threading.Lock()  # one reload at a time
        self._embed_lock = threading.Lock()  # the text model is called from one thread at a time
        self._embedder: Any = None
        self._cache: OrderedDict[str, Any] = OrderedDict()  # query text → embedding (see _embed)
        self._last_check = 0.0
        self._failed_stamp: tuple[int, int, int] | None = None
        self.reloads = 0
        self.reload_error: str | None = None
        self._snapshot = self._load()  # a failure here is the caller's error: nothing to serve
        self._schemas = {t["function"]["name"]: t["function"]["parameters"] for t in self.tool_schemas()}
        self._validators: dict[str, Any] = {}  # tool name → its compiled JSON Schema validator

    # -- loading ---------------------------------------------------------------------------
    def _embed(self, texts: list[str]) -> Any:
        """Query embeddings, the last :data:`CACHE_SIZE` distinct texts kept (an agent asks the same
        thing again and again: a cached query costs the search only)."""
        import numpy as np

        with self._embed_lock:
            missing = [t for t in dict.fromkeys(texts) if t not in self._cache]
            if missing:
                for t, vec in zip(missing, self._embedder(missing), strict=True):
                    self._cache[t] = np.asarray(vec)
            for t in texts:
                self._cache.move_to_end(t)
            while len(self._cache) > CACHE_SIZE:
                self._cache.popitem(last=False)
            return np.stack([self._cache[t] for t in texts]) if texts else np.zeros((0, 0), np.float32)

    def _load(self) -> Snapshot:
        from daaam_cli.artifacts.scene_graph_io import load_scene_graph
        from daaam_cli.query.agent import ToolBox
        from daaam_cli.query.embedding import QueryEmbedder

        stamp = _stamp(self.path)
        graph = load_scene_graph(self.path)
        embedder = QueryEmbedder(graph, self.cfg)  # checks the graph's text model
        if self._embedder is not None and getattr(self._embedder, "_cfg", None) == embedder._cfg:
            embedder = self._embedder  # same text model: keep the loaded one
        elif self._snapshot_or_none() is not None:
            embedder.model  # noqa: B018 - load the new model before the swap, not during a call
        if embedder is not self._embedder:
            with self._embed_lock:
                self._embedder, self._cache = embedder, OrderedDict()
        toolbox = ToolBox(graph, self._embed, self.cfg.query, with_time=True)
        return Snapshot(graph, toolbox, stamp, time.time())

    def _snapshot_or_none(self) -> Snapshot | None:
        return getattr(self, "_snapshot", None)

    def warm_up(self) -> None:
        """Load the text model now (the first search would otherwise pay for it)."""
        self._embed(["warm up"])

    def maybe_reload(self) -> bool:
        """Swap in a replaced scene_graph.json; True when the graph changed."""
        now = time.monotonic()
        if self.check_interval_s and now - self._last_check < self.check_interval_s:
            return False
        self._last_check = now
        stamp = _stamp(self.path)
        if stamp is None or stamp == self._snapshot.stamp or stamp == self._failed_stamp:
            return False
        if not self._reload_lock.acquire(blocking=False):
            return False  # another call is loading it; this one answers from the current graph
        try:
            stamp = _stamp(self.path)
            if stamp is None or stamp == self._snapshot.stamp or stamp == self._failed_stamp:
                return False
            try:
                fresh = self._load()
            except (DaaamError, OSError, ValueError, KeyError, TypeError) as exc:
                with self._lock:
                    self._failed_stamp = stamp
                    self.reload_error = f"{self.path}: {exc}"
                log.warning("kept the loaded scene graph: reloading %s failed: %s", self.path, exc)
                return False
            with self._lock:
                self._snapshot = fresh
                self._failed_stamp = None
                self.reload_error = None
                self.reloads += 1
            log.info("reloaded %s: %d objects", self.path, len(fresh.graph.objects))
            return True
        finally:
            self._reload_lock.release()

    @property
    def snapshot(self) -> Snapshot:
        return self._snapshot

    # -- serving ---------------------------------------------------------------------------
    @property
    def tool_names(self) -> list[str]:
        return list(self._schemas)

    def tool_schemas(self) -> list[dict[str, Any]]:
        """The tools as OpenAI ``function`` schemas, with ``at_s`` (and ``num_poses``)."""
        from daaam_cli.query.agent import tool_schemas

        return tool_schemas(self.cfg.query, with_time=True)

    def call(self, name: str, args: Mapping[str, Any] | None) -> Any:
        """Run tool ``name``; bad input raises :class:`~daaam_cli.errors.InputError`."""
        from daaam_cli.errors import InputError

        if args is not None and not isinstance(args, Mapping):
            raise InputError(f"the arguments of '{name}' must be a JSON object, found {args!r}")
        args = dict(args or {})
        self._validate(name, args)
        self.maybe_reload()
        return self._snapshot.toolbox.run(name, args)

    def _validate(self, name: str, args: dict[str, Any]) -> None:
        """Check ``args`` against the tool's JSON Schema (with jsonschema, when installed; the
        toolbox checks types and names either way)."""
        from daaam_cli.errors import InputError

        try:
            import jsonschema
        except ImportError:
            return
        schema = self._schemas.get(name)
        if schema is None:
            return  # the toolbox names the tools
        validator = self._validators.get(name)
        if validator is None:
            validator = self._validators[name] = jsonschema.Draft202012Validator(schema)
        err = jsonschema.exceptions.best_match(validator.iter_errors(args))
        if err is not None:
            where = ".".join(map(str, err.absolute_path))
            raise InputError(f"bad arguments for '{name}'" + (f" at '{where}'" if where else "") + f": {err.message}")

    def context(self, at_s: float | None) -> dict[str, Any]:
        """What the agent's prompt says of the moment: the current time and where the robot is."""
        from daaam_cli.query.agent import prompt_context

        self.maybe_reload()
        now, xyz = prompt_context(self._snapshot.graph, at_s)
        return {"now_s": now, "position_xyz": xyz}

    def summary(self) -> dict[str, Any]:
        """The graph at a glance: time span, counts, regions (the MCP resource, ``GET /summary``)."""
        self.maybe_reload()
        snap = self._snapshot
        g = snap.graph
        return {
            "scene_graph": str(self.path),
            "time_span_s": [float(g.agent[0].t_s), float(g.agent[-1].t_s)] if g.agent else [0.0, 0.0],
            "time_origin_ns": int(g.time_origin_ns),
            "counts": {"objects": len(g.objects), "dynamic_objects": sum(o.dynamic for o in g.objects),
                       "objects_with_class": sum(1 for o in g.objects if o.class_name),
                       "places": len(g.places), "regions": len(g.regions), "agent_poses": len(g.agent)},
            "regions": [{"id": r.id, "name": r.name, "num_objects": len(r.object_ids), "num_places": len(r.place_ids)}
                        for r in g.regions],
            "loaded_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(snap.loaded_at)),
            "reloads": self.reloads,
            "reload_error": self.reload_error,
        }
