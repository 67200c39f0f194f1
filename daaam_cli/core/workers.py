"""How many cores a run may use (``runtime.workers``) and the executors that follow it.

With one worker a run does all its work in one thread of one process: ingest reads and writes in
turn, the text embedder loads in the process that embeds, describe reads and detects between
windows, the map prepares each frame itself. With two (the default on a machine with two cores
or more) those overlap on a second core: a reader thread, a child process for the embedder and
one for the map's segmentation, threads in describe. The artifacts are the same either way.

The setting is process-wide (like the thread counts of OpenMP and BLAS): every entry point that
takes a whole config calls :func:`set_workers` (the CLI, ``run_pipeline``, the stages), and the
parts that overlap ask :func:`run_workers`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from typing import Any

_requested = 0
_arrow_threads: int | None = None  # pyarrow's own thread count before any set_workers


def usable_cores() -> int:
    """The cores this process may run on (its affinity on Linux)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def resolve_workers(requested: int) -> int:
    """``requested``, or for 0 one per usable core, at most 2."""
    return requested if requested > 0 else max(1, min(2, usable_cores()))


def set_workers(requested: int) -> None:
    """The run's ``runtime.workers`` (0: one per usable core, at most 2). With one, pyarrow's
    thread pool (Parquet decoding) gets one thread too."""
    global _requested, _arrow_threads
    _requested = int(requested)
    import pyarrow as pa

    if _arrow_threads is None:
        _arrow_threads = pa.cpu_count()
    pa.set_cpu_count(1 if run_workers() < 2 else _arrow_threads)


def run_workers() -> int:
    """The workers this run may use (see :func:`set_workers`)."""
    return resolve_workers(_requested)


class InlineExecutor(Executor):
    """An executor that runs each task at once, in the caller's thread (one worker)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - raised by future.result(), as a pool's would be
            future.set_exception(exc)
        return future


def background_executor(name: str) -> Executor:
    """One background thread named ``name`` with two workers, else the caller's own thread."""
    return ThreadPoolExecutor(1, thread_name_prefix=name) if run_workers() >= 2 else InlineExecutor()
