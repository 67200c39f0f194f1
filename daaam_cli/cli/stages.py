"""Pipeline stage commands: ingest, map, describe, optimize, cluster, export, run, realtime."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from daaam_cli.cli.options import GlobalOptions, command
from daaam_cli.errors import ConfigError

stages_app = typer.Typer()

PIPELINE = "Pipeline stages"
RUNS_DIR = Path("runs")
OutOpt = Annotated[Optional[Path], typer.Option(
    "--out", "-o", help="With a recording as RUN: the run directory (default runs/<recording name>/).")]


def is_run_dir(path: Path) -> bool:
    from daaam_cli.artifacts import layout

    return (Path(path) / layout.RUN_JSON).is_file()


def resolve_run(arg: Path, out: Optional[Path], stage: str, opts: GlobalOptions) -> Path:
    """The run directory a stage command works on. ``arg`` is a run directory, or a recording
    (bag, MCAP, dataset folder): then the stages before ``stage`` run on it into ``out``
    (default ``runs/<recording name>``) first, and the command goes on with that run."""
    from daaam_cli.cli.console import console
    from daaam_cli.errors import InputError

    arg = Path(arg)
    if is_run_dir(arg):
        if out is not None and Path(out).resolve() != arg.resolve():
            raise InputError(f"'{arg}' is a run directory; --out is only for a recording given as RUN")
        return arg
    from daaam_cli.sources.registry import detect_format

    try:
        detect_format(arg)
    except InputError as exc:
        if arg.is_dir() and not any(arg.iterdir()):
            raise InputError(f"'{arg}' is an empty folder, neither a run directory nor a recording; make it a run "
                             f"with `daaam ingest SRC --out {arg}` first, or give the recording itself")
        raise InputError(f"'{arg}' is neither a run directory (with run.json) nor a recording: {exc}") from None
    if out is None:
        out = RUNS_DIR / (arg.stem if arg.is_file() else arg.resolve().name)
        console.print(f"{arg} is a recording: running into {out} (choose another folder with --out)", soft_wrap=True)
    if is_run_dir(out) or not Path(out).exists() or not any(Path(out).iterdir()):
        from daaam_cli.batch import STAGE_ORDER, stage_runner
        from daaam_cli.cli.summaries import PipelineProgress

        cfg = opts.load_config_for(out)
        before = STAGE_ORDER[:STAGE_ORDER.index(stage)]
        with PipelineProgress(Path(out), final=False) as progress:
            for name in before:
                progress.update(name, "start", None)
                runner = stage_runner(name)
                outcome = runner(arg, Path(out), cfg, force=opts.force) if name == "ingest" else \
                    runner(Path(out), cfg, force=opts.force)
                progress.update(name, "done", outcome)
        return Path(out)
    raise InputError(f"--out '{out}' exists and is not a run directory; choose another folder")


@stages_app.command(rich_help_panel=PIPELINE)
@command
def ingest(
    src: Annotated[Path, typer.Argument(help="ROS 1 .bag, ROS 2 bag (folder, .db3, .mcap), MCAP file or dataset folder.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run directory to create or update.")],
    format: Annotated[Optional[str], typer.Option("--format", help="Force the source format (auto-detected).")] = None,
    rgb_topic: Annotated[Optional[str], typer.Option("--rgb-topic")] = None,
    depth_topic: Annotated[Optional[str], typer.Option("--depth-topic")] = None,
    camera_info_topic: Annotated[Optional[str], typer.Option("--camera-info-topic")] = None,
    instance_topic: Annotated[Optional[str], typer.Option("--instance-topic",
                                                          help="Ground-truth instance-id images.")] = None,
    pose_topic: Annotated[Optional[str], typer.Option("--pose-topic")] = None,
    world_frame: Annotated[Optional[str], typer.Option("--world-frame")] = None,
    camera_frame: Annotated[Optional[str], typer.Option("--camera-frame")] = None,
    max_frames: Annotated[Optional[int], typer.Option("--max-frames", help="Stop after N frames.")] = None,
    poses: Annotated[Optional[str], typer.Option(
        "--poses", help="given | estimate | auto (default: estimate only when the recording has no poses).")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Read RGB, depth, intrinsics and poses into RUN/ingest/frames.parquet (estimating the poses
    by RGB-D odometry with loop closure when the recording has none)."""
    from daaam_cli.cli.summaries import print_ingest_summary
    from daaam_cli.ingest.stage import run_ingest

    flags = {"format": format, "rgb_topic": rgb_topic, "depth_topic": depth_topic,
             "camera_info_topic": camera_info_topic, "instance_topic": instance_topic, "pose_topic": pose_topic, "world_frame": world_frame,
             "camera_frame": camera_frame, "max_frames": max_frames, "poses": poses}
    cfg = opts.load_config_for(out)
    for key, value in flags.items():  # explicit flags win over config files and --set
        if value is not None:
            setattr(cfg.ingest, key, value)
    outcome = run_ingest(Path(src), Path(out), cfg, force=opts.force)
    print_ingest_summary(outcome, Path(out))


@stages_app.command("map", rich_help_panel=PIPELINE)
@command
def map_(
    run: Annotated[Path, typer.Argument(help="Run directory (after ingest), or a recording (ingest runs first).")],
    out: OutOpt = None,
    debug_images: Annotated[Optional[int], typer.Option(
        "--debug-images", help="Write N overlay pictures of fragments and track ids to RUN/map/debug/.")] = None,
    segmenter: Annotated[Optional[str], typer.Option(
        "--segmenter", help="geometric (default), oracle (simulator ground truth) or fastsam.")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Segment, track and lift fragments to 3D; background volume; traversability places."""
    from daaam_cli.cli.summaries import print_map_summary
    from daaam_cli.mapping.stage import run_map

    run = resolve_run(run, out, "map", opts)
    cfg = opts.load_config_for(run)
    if segmenter is not None:
        cfg.map.segmenter.name = segmenter
    outcome = run_map(Path(run), cfg, force=opts.force, debug_images=debug_images)
    print_map_summary(outcome, Path(run))


@stages_app.command(rich_help_panel=PIPELINE)
@command
def describe(
    run: Annotated[Path, typer.Argument(help="Run directory (after map), or a recording (the stages before run first).")],
    out: OutOpt = None,
    describer: Annotated[Optional[str], typer.Option(
        "--describer", help="attributes (default), dam, hf or openai.")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Frame selection per window, batched localized captioning, embeddings."""
    from daaam_cli.cli.summaries import print_describe_summary
    from daaam_cli.describe.stage import run_describe

    run = resolve_run(run, out, "describe", opts)
    cfg = opts.load_config_for(run)
    if describer is not None:
        cfg.describe.describer.backend = describer
    outcome = run_describe(Path(run), cfg, force=opts.force)
    print_describe_summary(outcome, Path(run))


@stages_app.command(rich_help_panel=PIPELINE)
@command
def optimize(run: Annotated[Path, typer.Argument(help="Run directory (after describe), or a recording.")],
             out: OutOpt = None, *, opts: GlobalOptions) -> None:
    """Factor-graph optimisation of node positions and reconciliation of fragments."""
    from daaam_cli.cli.summaries import print_stage_result
    from daaam_cli.optimize.stage import run_optimize

    run = resolve_run(run, out, "optimize", opts)
    print_stage_result("optimize", run_optimize(Path(run), opts.load_config_for(run), force=opts.force), Path(run))


@stages_app.command(rich_help_panel=PIPELINE)
@command
def cluster(run: Annotated[Path, typer.Argument(help="Run directory (after optimize), or a recording.")],
            out: OutOpt = None, *, opts: GlobalOptions) -> None:
    """Regions from the places graph, objects to regions, region summaries."""
    from daaam_cli.cli.summaries import print_stage_result
    from daaam_cli.cluster.stage import run_cluster

    run = resolve_run(run, out, "cluster", opts)
    print_stage_result("cluster", run_cluster(Path(run), opts.load_config_for(run), force=opts.force), Path(run))


@stages_app.command(rich_help_panel=PIPELINE)
@command
def export(
    run: Annotated[Path, typer.Argument(help="Run directory (after cluster), or a recording.")],
    out: OutOpt = None,
    formats: Annotated[Optional[list[str]], typer.Option(
        "--format", help="json, graphml, spark-dsg, png, render (3D picture), rrd (Rerun), mcap (Foxglove), "
                         "colmap (a COLMAP model of the cameras and poses; needs only ingest) "
                         "(repeatable; default: export.formats).")] = None,
    rrd_images: Annotated[Optional[int], typer.Option(
        "--rrd-images", help="rrd/mcap: also write every N-th colour frame (rrd: with the objects' masks).")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Write the scene graph as JSON, GraphML, Spark-DSG, a top-down picture, and Rerun / Foxglove files;
    the cameras and poses as a COLMAP model."""
    from daaam_cli.cli.summaries import print_stage_result
    from daaam_cli.export.stage import run_export

    run = resolve_run(run, out, "export", opts)
    split = [f.strip() for item in formats or [] for f in item.split(",") if f.strip()] or None
    cfg = opts.load_config_for(run)
    if rrd_images is not None:
        if rrd_images < 0:
            raise ConfigError(f"--rrd-images must be ≥ 0, found {rrd_images}")
        cfg.export.rrd_images_every = rrd_images
    outcome = run_export(Path(run), cfg, split, force=opts.force)
    print_stage_result("export", outcome, Path(run))


@stages_app.command(rich_help_panel=PIPELINE)
@command
def run(
    src: Annotated[Path, typer.Argument(help="Recording or dataset folder.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run directory.")],
    segmenter: Annotated[Optional[str], typer.Option("--segmenter", help="geometric, oracle or fastsam.")] = None,
    describer: Annotated[Optional[str], typer.Option("--describer", help="attributes, dam, hf or openai.")] = None,
    poses: Annotated[Optional[str], typer.Option(
        "--poses", help="given | estimate | auto (default: estimate only when the recording has no poses).")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """All stages in batch: ingest → map → describe → optimize → cluster → export."""
    from daaam_cli.batch import run_pipeline
    from daaam_cli.cli.summaries import PipelineProgress

    cfg = opts.load_config_for(out)
    if segmenter is not None:
        cfg.map.segmenter.name = segmenter
    if describer is not None:
        cfg.describe.describer.backend = describer
    if poses is not None:
        cfg.ingest.poses = poses
    with PipelineProgress(Path(out)) as progress:
        run_pipeline(Path(src), Path(out), cfg, force=opts.force, on_stage=progress.update)


@stages_app.command(rich_help_panel=PIPELINE)
@command
def realtime(
    src: Annotated[Path, typer.Argument(help="Recording to replay at its sensor rate.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run directory.")],
    speed: Annotated[float, typer.Option("--speed", help="Replay speed (1 = the recording's own rate).")] = 1.0,
    on_overrun: Annotated[str, typer.Option(
        "--on-overrun", help="drop: frames the mapper cannot take are dropped (a live sensor); wait: the replay "
                             "waits.")] = "drop",
    view: Annotated[Optional[str], typer.Option(
        "--view", help="Show the growing graph live: foxglove (a WebSocket server on 127.0.0.1) or rerun (a "
                       "spawned viewer, or --view-url).")] = None,
    view_port: Annotated[int, typer.Option("--view-port", help="foxglove: the WebSocket port (0 = any free one).")
                         ] = 8765,
    view_url: Annotated[Optional[str], typer.Option(
        "--view-url", help="rerun: connect to this viewer (e.g. rerun+http://127.0.0.1:9876/proxy, as `rerun` prints) instead of "
                           "spawning one.")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """All stages chained through in-process queues at the sensor rate."""
    from daaam_cli.cli.console import console
    from daaam_cli.cli.summaries import print_realtime_summary
    from daaam_cli.realtime.runner import run_realtime

    cfg = opts.load_config_for(out)
    feed = None
    if view is not None:
        from daaam_cli.export.live import ViewFeed, ViewOptions, check_view, open_sink

        check_view(view)
        if view_port < 0 or view_port > 65535:
            raise ConfigError(f"--view-port must be 0–65535, found {view_port}")
        sink = open_sink(ViewOptions(view, port=view_port, url=view_url))
        if view == "foxglove":
            console.print(f"live view: ws://127.0.0.1:{sink.port} (Foxglove → Open connection → "
                                   "Foxglove WebSocket)")
        feed = ViewFeed(sink)
    summary = run_realtime(Path(src), Path(out), cfg, speed=speed, on_overrun=on_overrun, view=feed)
    print_realtime_summary(summary, Path(out))
