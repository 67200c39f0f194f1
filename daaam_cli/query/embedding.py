"""The query-text embedder of a scene graph: the text model its features were made with.

A graph records its feature models in ``feature_models`` (a
:class:`daaam_cli.models.embedder.FeatureRecord`: ``text_backend``, ``text_model``,
``text_dim``, ``image_*``); queries must be embedded with the same text model, or the
cosine scores mean nothing. The model is loaded lazily (first query), so commands that
need no embedding do not pay for it.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.errors import ConfigError, InputError

log = logging.getLogger(__name__)


def text_record(graph: SceneGraph) -> dict[str, Any]:
    """``{"backend", "model", "dim"}`` of the graph's text features ({} when not recorded)."""
    fm = graph.feature_models if isinstance(graph.feature_models, dict) else {}
    if "text_backend" in fm:
        return {"backend": fm.get("text_backend"), "model": fm.get("text_model"), "dim": fm.get("text_dim")}
    text = fm.get("text")
    if isinstance(text, str):
        return {"backend": text, "model": None, "dim": None}
    if isinstance(text, dict):
        return {"backend": text.get("backend") or text.get("name") or text.get("text_backend"),
                "model": text.get("model") or text.get("text_model"), "dim": text.get("dim") or text.get("text_dim")}
    return {}


def find_embedder_config(cfg: Any) -> Any:
    """The :class:`EmbedderConfig` inside the root config (wherever its section put it), else the defaults."""
    from daaam_cli.models.config import EmbedderConfig

    stack = [cfg]
    for _ in range(3):
        nxt = []
        for node in stack:
            if isinstance(node, EmbedderConfig):
                return node
            if dataclasses.is_dataclass(node) and not isinstance(node, type):
                nxt.extend(getattr(node, f.name) for f in dataclasses.fields(node))
        stack = nxt
    return EmbedderConfig()


class QueryEmbedder:
    """``embed(texts) → (N, dim)`` with the graph's text model, loaded on first use."""

    def __init__(self, graph: SceneGraph, cfg: Any = None):
        from daaam_cli.models.embedder import TEXT_EMBEDDERS

        self.record = text_record(graph)
        emb_cfg = find_embedder_config(cfg)
        backend = self.record.get("backend")
        if not backend:
            if any(o.feature is not None for o in graph.objects):
                log.warning("the scene graph does not record which text model made its features; embedding "
                            "queries with the configured '%s'", emb_cfg.text_backend)
            backend = emb_cfg.text_backend
        if backend not in TEXT_EMBEDDERS:
            raise InputError(
                f"the scene graph's text features were made with '{backend}'"
                + (f" ({self.record['model']})" if self.record.get("model") else "")
                + f", which this daaam cannot embed queries with (available: {', '.join(TEXT_EMBEDDERS)}); "
                "rebuild the graph with one of them (`daaam describe RUN --force` …)")
        if backend == "sentence-transformers":
            recorded = self.record.get("model")
            path = emb_cfg.text_model_path
            if not path:
                raise ConfigError(f"the scene graph's text features were made with the sentence-transformers model "
                                  f"'{recorded}'; set its local folder with --set <embedder section>.text_model_path=DIR")
            if recorded and os.path.basename(os.path.normpath(path)) != recorded:
                log.warning("text_model_path '%s' is not the recorded text model '%s'", path, recorded)
        self.backend = backend
        self._cfg = dataclasses.replace(emb_cfg, text_backend=backend)
        self._model: Any = None

    @property
    def model(self) -> Any:
        if self._model is None:
            from daaam_cli.models.embedder import make_text_embedder

            self._model = make_text_embedder(self._cfg)
            dim = self.record.get("dim")
            if dim and int(dim) != int(self._model.dim):
                raise InputError(f"the scene graph's text features are {dim}-d but '{self.backend}' embeds "
                                 f"{self._model.dim}-d; the graph was made with another model")
            recorded = self.record.get("model")
            if recorded and recorded != self._model.model:
                log.info("recorded text model '%s', query model '%s'", recorded, self._model.model)
        return self._model

    def __call__(self, texts: Sequence[str]) -> np.ndarray:
        return self.model.embed(list(texts))


def query_embedder(graph: SceneGraph, cfg: Any = None) -> QueryEmbedder:
    """The embedder for ``graph``'s queries (checked now, loaded on first call)."""
    return QueryEmbedder(graph, cfg)
