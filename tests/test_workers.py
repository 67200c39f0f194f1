"""runtime.workers: one worker does the run's work in one thread of one process, two overlap it on
a second core. Whole runs with one and two workers are compared byte for byte in test_pipeline
(the killed-run test) and one-worker ingest in test_sources_rosbag."""

from __future__ import annotations

import multiprocessing as mp
import threading

import pytest

from daaam_cli.core import workers
from daaam_cli.core.workers import InlineExecutor, background_executor, resolve_workers, run_workers, set_workers


@pytest.fixture
def one_worker():
    set_workers(1)
    yield
    set_workers(0)


def test_zero_means_the_usable_cores_at_most_two():
    assert resolve_workers(0) == max(1, min(2, workers.usable_cores()))
    assert resolve_workers(1) == 1 and resolve_workers(3) == 3


def test_the_inline_executor_runs_at_once_and_keeps_errors_for_result():
    seen = []
    with InlineExecutor() as ex:
        done = ex.submit(lambda x: seen.append(x) or x * 2, 21)
        assert seen == [21] and done.done() and done.result() == 42  # ran before submit returned
        failed = ex.submit(lambda: 1 / 0)
        with pytest.raises(ZeroDivisionError):
            failed.result()


def test_one_worker_runs_background_work_in_the_callers_thread(one_worker):
    import pyarrow as pa

    assert run_workers() == 1 and pa.cpu_count() == 1
    with background_executor("daaam-test") as ex:
        assert isinstance(ex, InlineExecutor)
        assert ex.submit(threading.get_ident).result() == threading.get_ident()
    set_workers(2)
    assert pa.cpu_count() >= 1
    with background_executor("daaam-test") as ex:
        assert ex.submit(threading.get_ident).result() != threading.get_ident()


def test_one_worker_loads_the_text_embedder_in_this_process_when_needed(one_worker):
    from daaam_cli.models.config import EmbedderConfig
    from daaam_cli.models.embedder_process import text_embedder_ahead

    before = {p.pid for p in mp.active_children()}
    get, proc = text_embedder_ahead(EmbedderConfig())
    assert proc is None and callable(get)
    assert {p.pid for p in mp.active_children()} == before  # no child started, nothing loading
