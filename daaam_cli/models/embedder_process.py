"""The text embedder in a child process, loaded while the caller works.

Loading sentence-transformers is several seconds of imports (torch, transformers, scikit-learn),
nearly all of it Python: in a background thread it holds this process's GIL for that long and
stalls the stage's own work (the describe stage of the demo ran 12 s with the loading thread and
7 s with the model already loaded). A spawned child loads it on a core of its own and embeds
there; its embeddings are the in-process embedder's bit for bit (same model, same torch
threads; tested). The child is shared by every later stage of the process and ends with it.

:func:`text_embedder_ahead` is what a stage calls: it starts the loading and returns a callable
that gives the embedder once it is needed. When this process has sentence-transformers imported
already (the imports are the cost), the model is loaded here, in a thread, as before.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import os
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import astuple
from typing import Any

import numpy as np

from daaam_cli.models.config import EmbedderConfig
from daaam_cli.models.embedder import TextEmbedder, make_text_embedder, prefetch_text_embedder


def _child_main(cfg: EmbedderConfig, conn: Any) -> None:
    """The child: load the embedder, report (name, model, dim), then embed each list of texts
    it is sent until it is sent None, or until the parent is gone (killed: the pipe closes).

    Sent None, it ends at once (``os._exit``): it holds no file and no other process, and the
    interpreter's teardown of torch and transformers took 1.3 s that the parent, joining it at
    exit, waited for after the last stage had finished."""
    _thread_lock_for_progress_bars()
    try:
        try:
            embedder = make_text_embedder(cfg)
            reply: tuple[str, Any] = ("ok", (embedder.name, embedder.model, int(embedder.dim)))
        except BaseException as exc:  # noqa: BLE001 - sent to the parent, which raises it
            conn.send(("error", _portable(exc)))
            return
        conn.send(reply)
        while (texts := conn.recv()) is not None:
            try:
                reply = ("ok", embedder.embed(texts))
            except Exception as exc:  # noqa: BLE001 - sent to the parent, which raises it
                reply = ("error", _portable(exc))
            conn.send(reply)
    except (EOFError, OSError):  # the parent is gone
        return
    conn.close()
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    os._exit(0)


def _thread_lock_for_progress_bars() -> None:
    """tqdm (sentence-transformers' progress bars) otherwise makes a multiprocessing lock, a named
    semaphore that the resource tracker reports as leaked when the run ends; bars in this one
    process need only a thread lock."""
    try:
        from tqdm import tqdm
    except ImportError:
        return
    tqdm.set_lock(threading.RLock())


def _portable(exc: BaseException) -> BaseException:
    """The exception itself when it survives pickling, else a RuntimeError with its text."""
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001
        return RuntimeError(f"{type(exc).__name__}: {exc}")


class TextEmbedderProcess:
    """A :class:`~daaam_cli.models.embedder.TextEmbedder` of ``cfg`` loaded and run in a spawned
    child process. :meth:`embedder` waits until it is loaded; errors of the child (a missing model
    folder, …) are raised there and by ``embed``, as the in-process embedder raises them."""

    def __init__(self, cfg: EmbedderConfig) -> None:
        ctx = mp.get_context("spawn")  # fork would copy this process's threads in whatever state
        self._conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_child_main, args=(cfg, child), name="daaam-embedder", daemon=True)
        self.proc.start()
        child.close()
        self._lock = threading.Lock()
        self._remote: _RemoteTextEmbedder | None = None
        self._failed: BaseException | None = None

    def embedder(self) -> TextEmbedder:
        with self._lock:
            if self._failed is not None:
                raise self._failed
            if self._remote is None:
                try:
                    name, model, dim = self._receive()
                except BaseException as exc:
                    self._failed = exc
                    raise
                self._remote = _RemoteTextEmbedder(self, name, model, dim)
            return self._remote

    def embed(self, texts: Sequence[str]) -> np.ndarray:
        with self._lock:
            self._conn.send(list(texts))
            return self._receive()

    def _receive(self) -> Any:
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            self.proc.join(1.0)
            raise RuntimeError(f"the text embedder's process ended unexpectedly (exit code {self.proc.exitcode})") \
                from None
        if kind == "error":
            raise payload
        return payload

    @property
    def alive(self) -> bool:
        return self.proc.is_alive() and self._failed is None

    def peak_rss_mb(self) -> float | None:
        """The child's peak resident memory so far, MB (Linux; None elsewhere or once it ended)."""
        try:
            with open(f"/proc/{self.proc.pid}/status") as f:
                for line in f:
                    if line.startswith("VmHWM:"):
                        return round(int(line.split()[1]) / 1024, 1)
        except OSError:
            pass
        return None

    def close(self) -> None:
        """Stop the child: at once when it was never used (it may still be importing), else once
        it has read the stop."""
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self.proc.join(5.0 if self._remote is not None else 0.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(1.0)
        self._conn.close()


class _RemoteTextEmbedder:
    """The child's embedder as this process sees it."""

    def __init__(self, owner: TextEmbedderProcess, name: str, model: str, dim: int) -> None:
        self._owner = owner
        self.name, self.model, self.dim = name, model, dim

    def embed(self, texts: Sequence[str]) -> np.ndarray:
        texts = list(texts)
        if not texts:
            return np.zeros((0, self.dim), dtype=np.float32)
        return self._owner.embed(texts)

    def peak_rss_mb(self) -> float | None:
        """The child process's peak resident memory so far, MB."""
        return self._owner.peak_rss_mb()


_SHARED: dict[tuple[Any, ...], TextEmbedderProcess] = {}
_SHARED_LOCK = threading.Lock()


def shared_text_embedder_process(cfg: EmbedderConfig) -> TextEmbedderProcess:
    """The child process embedding with ``cfg``, started on first use and kept for the process's life."""
    key = astuple(cfg)
    with _SHARED_LOCK:
        proc = _SHARED.get(key)
        if proc is None or not proc.alive:
            proc = _SHARED[key] = TextEmbedderProcess(cfg)
        return proc


@atexit.register
def _close_shared() -> None:
    for proc in _SHARED.values():
        proc.close()
    _SHARED.clear()


def text_embedder_ahead(cfg: EmbedderConfig | None = None) -> tuple[Callable[[], TextEmbedder],
                                                                       TextEmbedderProcess | None]:
    """Start loading the text embedder of ``cfg`` now; returns (a callable that gives it, waiting
    for it, and the child process it runs in, or None when it is loaded in this process)."""
    from daaam_cli.core.workers import run_workers

    cfg = cfg or EmbedderConfig()
    if run_workers() < 2:  # one worker: loaded here when first needed
        return (lambda: make_text_embedder(cfg)), None
    if "sentence_transformers" in sys.modules:  # imported here already: loading it here costs little
        prefetch_text_embedder(cfg)
        return (lambda: make_text_embedder(cfg)), None
    proc = shared_text_embedder_process(cfg)
    return proc.embedder, proc
