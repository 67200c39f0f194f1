"""The batch runner: every stage in order over the files of one run directory."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from daaam_cli.artifacts.run_dir import StageOutcome

STAGE_ORDER = ("ingest", "map", "describe", "optimize", "cluster", "export")


def stage_runner(name: str) -> Callable[..., StageOutcome]:
    if name == "ingest":
        from daaam_cli.ingest.stage import run_ingest

        return run_ingest
    if name == "map":
        from daaam_cli.mapping.stage import run_map

        return run_map
    if name == "describe":
        from daaam_cli.describe.stage import run_describe

        return run_describe
    if name == "optimize":
        from daaam_cli.optimize.stage import run_optimize

        return run_optimize
    if name == "cluster":
        from daaam_cli.cluster.stage import run_cluster

        return run_cluster
    from daaam_cli.export.stage import run_export

    return run_export


def _start_text_embedder(cfg: Any) -> None:
    from daaam_cli.models.embedder_process import text_embedder_ahead

    text_embedder_ahead(cfg.describe.embedder)


def run_pipeline(src: Path, out: Path, cfg: Any, force: bool = False,
                 on_stage: Callable[[str, str, StageOutcome | None], None] | None = None) -> dict[str, StageOutcome]:
    """ingest → map → describe → optimize → cluster → export. ``on_stage(name, 'start'|'done', outcome)``.

    ``force`` reruns every stage; otherwise stages whose inputs are unchanged are skipped,
    and a stage after a rerun one always reruns (its input fingerprint changed). With two map
    workers the map takes each frame as ingest writes it (:func:`_ingest_and_map`).
    """
    from daaam_cli.core.workers import set_workers

    def report(name: str, event: str, outcome: StageOutcome | None = None) -> None:
        if on_stage:
            on_stage(name, event, outcome)

    set_workers(cfg.runtime.workers)

    outcomes: dict[str, StageOutcome] = {}
    for name in STAGE_ORDER:
        if name in outcomes:  # map, run alongside ingest
            continue
        report(name, "start")
        run = stage_runner(name)
        # Describe's text embedder loads in a process of its own where a core is free: while
        # ingest runs (its reader thread and Parquet's writer leave a third of the second core),
        # or, when ingest is up to date, once map's frames are mapped. Started once per process.
        if name == "ingest" and _maps_while_ingesting(cfg):
            outcomes.update(_ingest_and_map(src, out, cfg, force, report))
            continue
        if name == "ingest":
            outcome = run(src, out, cfg, force=force, on_start=lambda: _start_text_embedder(cfg))
        elif name == "map":
            outcome = run(out, cfg, force=force, on_frames_done=lambda: _start_text_embedder(cfg))
        else:
            outcome = run(out, cfg, force=force)
        outcomes[name] = outcome
        report(name, "done", outcome)
    return outcomes


def _maps_while_ingesting(cfg: Any) -> bool:
    """Map alongside ingest when the map has two workers (the prepare process takes the frames
    as they come; with one, the map's own thread would only contend with ingest's) and no
    debug images (their spacing needs the number of frames)."""
    from daaam_cli.mapping.prepare import map_workers

    return map_workers(cfg.map.workers) >= 2 and not cfg.map.debug_images


def _ingest_and_map(src: Path, out: Path, cfg: Any, force: bool,
                    report: Callable[..., None]) -> dict[str, StageOutcome]:
    """Ingest in a thread, the map in this one, on each frame as ingest writes it (an
    :class:`~daaam_cli.ingest.feed.IngestFeed`); the artifacts are those of the two stages one
    after the other. Ingest's line is reported once every frame is mapped, then the map's.

    When ingest is up to date, or estimates its poses (final only at its end), the map runs
    from the file after it. A map that fails lets ingest finish its file (as run one after the
    other); an interrupt stops both. A run folder this call created is removed when ingest did
    not complete, as a failed ingest does on its own.
    """
    import dataclasses
    import shutil
    import threading

    from daaam_cli.ingest.feed import IngestFeed
    from daaam_cli.ingest.stage import run_ingest
    from daaam_cli.mapping.stage import run_map

    created = not Path(out).exists()
    Path(out).mkdir(parents=True, exist_ok=True)  # one stage must not remove it under the other
    feed = IngestFeed()

    def ingest() -> None:
        try:
            outcome = run_ingest(src, out, cfg, force=force, on_start=lambda: _start_text_embedder(cfg), feed=feed)
        except BaseException as exc:  # noqa: BLE001 - raised in the map's thread
            feed.end(error=exc)
        else:
            feed.end(outcome)

    thread = threading.Thread(target=ingest, name="daaam-ingest", daemon=True)
    thread.start()
    outcomes: dict[str, StageOutcome] = {}

    def ingest_done(alongside: bool = False) -> None:
        outcomes["ingest"] = feed.wait_done()
        shown = outcomes["ingest"]
        if alongside:  # (for the progress line only: the ledger's result is the stage's own)
            shown = dataclasses.replace(shown, result={**shown.result, "map_alongside": True})
        report("ingest", "done", shown)
        report("map", "start")

    try:
        if feed.wait_open():
            def frames_done() -> None:
                ingest_done(alongside=True)
                _start_text_embedder(cfg)

            outcomes["map"] = run_map(out, cfg, force=force, on_frames_done=frames_done, feed=feed)
            if "ingest" not in outcomes:  # the map was up to date: it took no frames
                feed.detach()
                ingest_done()
        else:
            thread.join()
            ingest_done()
            outcomes["map"] = run_map(out, cfg, force=force, on_frames_done=lambda: _start_text_embedder(cfg))
        report("map", "done", outcomes["map"])
        return outcomes
    except BaseException as exc:
        if isinstance(exc, Exception):
            feed.detach()  # a failed map: ingest finishes its file, as it would have before the map
        else:
            feed.stop()  # an interrupt: ingest stops at its next frame
        thread.join()
        if created and feed.outcome is None:
            shutil.rmtree(out, ignore_errors=True)
        raise
