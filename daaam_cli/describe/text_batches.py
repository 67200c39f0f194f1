"""Description texts embedded in fixed groups while the windows are still being described.

The describe stage used to embed every distinct text in one call once the last window was
described, so the text embedder's process waited through the windows and the stage waited for it
at the end. :class:`TextBatches` takes the texts as each window's descriptions come back and
embeds them in groups of ``group``, in the order they first came, on an executor: with two
workers a thread that waits for the embedder's process while this one describes, with one worker
inline. A text embedded once is never embedded again.

The groups depend only on the texts and their order, never on timing, so a one-worker run and a
two-worker run get the same vectors bit for bit. That matters because an embedding's last bits
depend on the other texts of its batch (the padding of the longest one).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, Future
from typing import Any

import numpy as np


class TextBatches:
    """Distinct texts → embeddings, made ``group`` texts at a time by ``executor`` with the text
    embedder ``get_embedder()`` gives (it may wait for the model to load)."""

    def __init__(self, get_embedder: Callable[[], Any], executor: Executor, group: int = 64) -> None:
        self._get = get_embedder
        self._executor = executor
        self._group = max(1, int(group))
        self._pending: list[str] = []
        self._queued: set[str] = set()
        self._where: dict[str, tuple[Future[np.ndarray], int]] = {}
        self._lock = threading.Lock()  # the groups' own accounting, kept where they run
        self._embedder: Any = None
        self.groups = 0
        self.embed_s = 0.0  # in the embedder's calls
        self.waited_for_model_s = 0.0  # for the embedder to be loaded, before the first group

    @property
    def distinct(self) -> int:
        """Distinct texts taken so far."""
        return len(self._where) + len(self._pending)

    def add(self, texts: Iterable[str]) -> None:
        """Take ``texts``; every full group of new ones is handed to the executor."""
        for text in texts:
            if text in self._where or text in self._queued:
                continue
            self._pending.append(text)
            self._queued.add(text)
            if len(self._pending) >= self._group:
                self._submit()

    def embedder(self) -> Any:
        """The text embedder (waits for it to be loaded)."""
        with self._lock:
            if self._embedder is None:
                t = time.perf_counter()
                self._embedder = self._get()
                self.waited_for_model_s += time.perf_counter() - t
            return self._embedder

    def vectors(self, texts: Sequence[str]) -> np.ndarray:
        """(len(texts), dim) float32: the embedding of each of ``texts`` (those not taken yet are
        embedded now, after the others, in groups as :meth:`add` makes them). Waits for every
        group they are in; an error of the embedder is raised here."""
        self.add(texts)
        if self._pending:
            self._submit()
        if not texts:
            return np.zeros((0, int(self.embedder().dim)), np.float32)
        rows = [self._where[t] for t in texts]
        return np.stack([future.result()[k] for future, k in rows]).astype(np.float32, copy=False)

    def _submit(self) -> None:
        group, self._pending = self._pending, []
        self._queued.difference_update(group)
        future = self._executor.submit(self._embed, group)
        for k, text in enumerate(group):
            self._where[text] = (future, k)
        self.groups += 1

    def _embed(self, group: list[str]) -> np.ndarray:
        embedder = self.embedder()
        t = time.perf_counter()
        vectors = np.asarray(embedder.embed(group), np.float32)
        with self._lock:
            self.embed_s += time.perf_counter() - t
        return vectors
