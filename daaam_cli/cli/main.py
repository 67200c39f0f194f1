"""The ``daaam`` command line and its single error boundary.

Commands are thin: check arguments, build the config, call one function of a stage's
wiring module. Heavy libraries (numpy, open3d, torch) are imported inside the commands so
that ``daaam --help`` stays fast.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from daaam_cli import __version__
from daaam_cli.cli.options import GlobalOptions, command

app = typer.Typer(
    name="daaam",
    help="Turn RGB-D recordings with poses into a 4D scene graph (DAAAM, CVPR 2026).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
eval_app = typer.Typer(help="Score answers and memories: NaVQA / OC-NaVQA, agent runs, memory metrics.",
                       no_args_is_help=True)
config_app = typer.Typer(help="Show and check configuration.", no_args_is_help=True)
app.add_typer(eval_app, name="eval", rich_help_panel="Evaluation")
app.add_typer(config_app, name="config", rich_help_panel="Utilities")

PIPELINE = "Pipeline stages"
QUERY = "Querying the memory"


def _not_built(name: str) -> None:
    from daaam_cli.errors import NotBuiltError

    raise NotBuiltError(f"'daaam {name}' is part of the design but not built in daaam {__version__} yet")


def _version(value: bool) -> None:
    if value:
        typer.echo(f"daaam {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Turn RGB-D recordings with poses into a 4D scene graph (DAAAM, CVPR 2026)."""


# -- pipeline ---------------------------------------------------------------------------------

@app.command(rich_help_panel=PIPELINE)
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
    *,
    opts: GlobalOptions,
) -> None:
    """Read RGB, depth, intrinsics and poses into RUN/ingest/frames.parquet."""
    from daaam_cli.cli.summaries import print_ingest_summary
    from daaam_cli.ingest.stage import run_ingest

    flags = {"format": format, "rgb_topic": rgb_topic, "depth_topic": depth_topic,
             "camera_info_topic": camera_info_topic, "instance_topic": instance_topic, "pose_topic": pose_topic, "world_frame": world_frame,
             "camera_frame": camera_frame, "max_frames": max_frames}
    cfg = opts.load_config_for(out)
    for key, value in flags.items():  # explicit flags win over config files and --set
        if value is not None:
            setattr(cfg.ingest, key, value)
    outcome = run_ingest(Path(src), Path(out), cfg, force=opts.force)
    print_ingest_summary(outcome, Path(out))


@app.command("map", rich_help_panel=PIPELINE)
@command
def map_(
    run: Annotated[Path, typer.Argument(help="Run directory (after ingest).")],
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

    cfg = opts.load_config_for(run)
    if segmenter is not None:
        cfg.map.segmenter.name = segmenter
    outcome = run_map(Path(run), cfg, force=opts.force, debug_images=debug_images)
    print_map_summary(outcome, Path(run))


@app.command(rich_help_panel=PIPELINE)
@command
def describe(
    run: Annotated[Path, typer.Argument(help="Run directory (after map).")],
    describer: Annotated[Optional[str], typer.Option(
        "--describer", help="attributes (default), dam, hf or openai.")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Frame selection per window, batched localized captioning, embeddings."""
    from daaam_cli.cli.summaries import print_describe_summary
    from daaam_cli.describe.stage import run_describe

    cfg = opts.load_config_for(run)
    if describer is not None:
        cfg.describe.describer.backend = describer
    outcome = run_describe(Path(run), cfg, force=opts.force)
    print_describe_summary(outcome, Path(run))


@app.command(rich_help_panel=PIPELINE)
@command
def optimize(run: Annotated[Path, typer.Argument(help="Run directory (after describe).")], *,
             opts: GlobalOptions) -> None:
    """Factor-graph optimisation of node positions and reconciliation of fragments."""
    from daaam_cli.cli.summaries import print_stage_result
    from daaam_cli.optimize.stage import run_optimize

    print_stage_result("optimize", run_optimize(Path(run), opts.load_config_for(run), force=opts.force), Path(run))


@app.command(rich_help_panel=PIPELINE)
@command
def cluster(run: Annotated[Path, typer.Argument(help="Run directory (after optimize).")], *,
            opts: GlobalOptions) -> None:
    """Regions from the places graph, objects to regions, region summaries."""
    from daaam_cli.cli.summaries import print_stage_result
    from daaam_cli.cluster.stage import run_cluster

    print_stage_result("cluster", run_cluster(Path(run), opts.load_config_for(run), force=opts.force), Path(run))


@app.command(rich_help_panel=PIPELINE)
@command
def export(
    run: Annotated[Path, typer.Argument(help="Run directory (after cluster).")],
    formats: Annotated[Optional[list[str]], typer.Option(
        "--format", help="json, graphml, spark-dsg, png (repeatable; default: all).")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Write the scene graph as JSON, GraphML, Spark-DSG and a top-down picture."""
    from daaam_cli.cli.summaries import print_stage_result
    from daaam_cli.export.stage import run_export

    split = [f.strip() for item in formats or [] for f in item.split(",") if f.strip()] or None
    outcome = run_export(Path(run), opts.load_config_for(run), split, force=opts.force)
    print_stage_result("export", outcome, Path(run))


@app.command(rich_help_panel=PIPELINE)
@command
def run(
    src: Annotated[Path, typer.Argument(help="Recording or dataset folder.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run directory.")],
    segmenter: Annotated[Optional[str], typer.Option("--segmenter", help="geometric, oracle or fastsam.")] = None,
    describer: Annotated[Optional[str], typer.Option("--describer", help="attributes, dam, hf or openai.")] = None,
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
    with PipelineProgress(Path(out)) as progress:
        run_pipeline(Path(src), Path(out), cfg, force=opts.force, on_stage=progress.update)


@app.command(rich_help_panel=PIPELINE)
@command
def realtime(
    src: Annotated[Path, typer.Argument(help="Recording to replay at its sensor rate.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run directory.")],
    speed: Annotated[float, typer.Option("--speed", help="Replay speed (1 = the recording's own rate).")] = 1.0,
    on_overrun: Annotated[str, typer.Option(
        "--on-overrun", help="drop: frames the mapper cannot take are dropped (a live sensor); wait: the replay "
                             "waits.")] = "drop",
    *,
    opts: GlobalOptions,
) -> None:
    """All stages chained through in-process queues at the sensor rate."""
    from daaam_cli.cli.summaries import print_realtime_summary
    from daaam_cli.realtime.runner import run_realtime

    cfg = opts.load_config_for(out)
    summary = run_realtime(Path(src), Path(out), cfg, speed=speed, on_overrun=on_overrun)
    print_realtime_summary(summary, Path(out))


@app.command(rich_help_panel="Data")
@command
def sim(
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (recording.mcap, ground_truth.json, questions.json).")],
    seed: Annotated[Optional[int], typer.Option("--seed", help="Seed of everything random (sim.seed).")] = None,
    duration: Annotated[Optional[float], typer.Option("--duration", help="Recording length, seconds.")] = None,
    rate: Annotated[Optional[float], typer.Option("--rate", help="Frame rate, Hz.")] = None,
    width: Annotated[Optional[int], typer.Option("--width", help="Image width, pixels.")] = None,
    height: Annotated[Optional[int], typer.Option("--height", help="Image height, pixels.")] = None,
    preset: Annotated[Optional[str], typer.Option("--preset", help="configs/sim_NAME.yaml: small, apartment, long, replica.")] = None,
    mesh: Annotated[Optional[Path], typer.Option("--mesh", help="Render this mesh (vertex colours) instead of a procedural scene.")] = None,
    trajectory: Annotated[Optional[Path], typer.Option("--trajectory", help="With --mesh: camera-to-world poses, 16 numbers a line (Replica traj.txt).")] = None,
    max_frames: Annotated[Optional[int], typer.Option("--max-frames", help="With --mesh: stop after N poses.")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Render a synthetic RGB-D recording (ROS 2 MCAP) with full ground truth and questions."""
    import json

    from daaam_cli.cli.console import console, track
    from daaam_cli.configuration import load_config
    from daaam_cli.sim.stage import load_preset, run_sim, summary_lines

    flags = {"seed": seed, "duration_s": duration, "rate_hz": rate, "width": width, "height": height,
             "mesh_path": mesh, "trajectory_path": trajectory, "max_frames": max_frames}
    # paths as JSON strings (valid YAML), so that a name like "yes" or "1.0" stays a string
    overrides = [f"sim.{k}={json.dumps(str(v)) if isinstance(v, Path) else v}" for k, v in flags.items()
                 if v is not None] + opts.set
    base = load_preset(preset) if preset else None
    cfg = load_config(opts.config, overrides, base=base)
    outcome = run_sim(Path(out), cfg, force=opts.force, progress=track)
    for line in summary_lines(outcome):
        console.print(line, soft_wrap=True)


# -- querying ---------------------------------------------------------------------------------

RunArg = Annotated[Path, typer.Argument(help="Run directory, or a scene_graph.json file.")]
AtOpt = Annotated[Optional[float], typer.Option(
    "--at", metavar="SECONDS", help="See only what had been observed by then (seconds from start).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the results as JSON on stdout.")]


def _memory(run: Path, opts: GlobalOptions) -> tuple:
    """(graph, config) of RUN or of a scene_graph.json file."""
    from daaam_cli.artifacts.scene_graph_io import load_scene_graph
    from daaam_cli.cli.query_views import run_dir_of

    return load_scene_graph(Path(run)), opts.load_config_for(run_dir_of(Path(run)))


def _check_at(at: Optional[float]) -> None:
    from daaam_cli.errors import InputError

    if at is not None and not at >= 0:
        raise InputError(f"--at must be seconds from the start of the recording (>= 0), found {at}")


@app.command(rich_help_panel=QUERY)
@command
def search(
    run: RunArg,
    text: Annotated[str, typer.Argument(help="What to look for, e.g. 'a red mug'.")],
    top_k: Annotated[int, typer.Option("--top-k", min=1, help="Number of results.")] = 10,
    at: AtOpt = None,
    as_json: JsonOpt = False,
    *,
    opts: GlobalOptions,
) -> None:
    """Semantic search over object descriptions (agent tool semantic_search)."""
    from daaam_cli.query import tools
    from daaam_cli.query.embedding import query_embedder

    _check_at(at)
    graph, cfg = _memory(run, opts)
    results = tools.semantic_search(graph, text, query_embedder(graph, cfg), top_k=top_k, at_s=at)
    _show_objects(results, f"search '{text}'", at, as_json)


def _show_objects(results: list, what: str, at: Optional[float], as_json: bool) -> None:
    from daaam_cli.cli.query_views import print_json, print_objects

    if as_json:
        print_json(results)
    else:
        print_objects(results, what, at)


@app.command("fragments-in-radius", rich_help_panel=QUERY)
@command
def fragments_in_radius(
    run: RunArg,
    position: Annotated[tuple[float, float, float], typer.Option(
        "--position", metavar="X Y Z", help="Centre, metres in the world frame.")],
    radius: Annotated[float, typer.Option("--radius", help="Radius, metres.")] = 2.0,
    at: AtOpt = None,
    as_json: JsonOpt = False,
    *,
    opts: GlobalOptions,
) -> None:
    """Objects within a radius of a position, nearest first (agent tool)."""
    from daaam_cli.query import tools

    _check_at(at)
    graph, _ = _memory(run, opts)
    results = tools.fragments_in_radius(graph, list(position), radius_m=radius, at_s=at)
    _show_objects(results, f"within {radius:g} m of [{', '.join(f'{x:g}' for x in position)}]", at, as_json)


@app.command(rich_help_panel=QUERY)
@command
def regions(run: RunArg, at: AtOpt = None, as_json: JsonOpt = False, *, opts: GlobalOptions) -> None:
    """Region summaries with entry/exit times and positions (agent tool region_information)."""
    from daaam_cli.cli.query_views import print_json, print_regions
    from daaam_cli.query import tools

    _check_at(at)
    graph, _ = _memory(run, opts)
    results = tools.region_information(graph, at_s=at)
    print_json(results) if as_json else print_regions(results, at)


@app.command("objects-in-region", rich_help_panel=QUERY)
@command
def objects_in_region(
    run: RunArg,
    region_id: Annotated[int, typer.Argument(help="Region id (see `daaam regions`).")],
    text: Annotated[str, typer.Argument(help="What to look for.")],
    top_k: Annotated[int, typer.Option("--top-k", min=1, help="Number of results.")] = 10,
    at: AtOpt = None,
    as_json: JsonOpt = False,
    *,
    opts: GlobalOptions,
) -> None:
    """Semantic search restricted to one region (agent tool)."""
    from daaam_cli.query import tools
    from daaam_cli.query.embedding import query_embedder

    _check_at(at)
    graph, cfg = _memory(run, opts)
    results = tools.objects_in_region(graph, region_id, text, query_embedder(graph, cfg), top_k=top_k, at_s=at)
    _show_objects(results, f"region {region_id}: '{text}'", at, as_json)


@app.command(rich_help_panel=QUERY)
@command
def trajectory(
    run: RunArg,
    start: Annotated[float, typer.Option("--start", metavar="SECONDS", help="Start, seconds from start.")],
    end: Annotated[float, typer.Option("--end", metavar="SECONDS", help="End, seconds from start.")],
    num: Annotated[int, typer.Option("--num", min=1, help="Number of equally spaced poses.")] = 10,
    at: AtOpt = None,
    as_json: JsonOpt = False,
    *,
    opts: GlobalOptions,
) -> None:
    """The robot's poses (position + heading) between two times (agent tool agent_trajectory)."""
    from daaam_cli.cli.query_views import print_json, print_trajectory
    from daaam_cli.query import tools

    _check_at(at)
    graph, _ = _memory(run, opts)
    results = tools.agent_trajectory(graph, start, end, num_poses=num, at_s=at)
    print_json(results) if as_json else print_trajectory(results, at)


@app.command(rich_help_panel=QUERY)
@command
def query(
    run: RunArg,
    question: Annotated[str, typer.Argument(help="Question for the agent.")],
    at: Annotated[Optional[float], typer.Option(
        "--at", metavar="SECONDS", help="The question's current time (seconds from start); the memory is cut "
                                        "to it. Default: a 'current time is … seconds from start' prefix, else "
                                        "the end of the recording.")] = None,
    answer_type: Annotated[Optional[str], typer.Option(
        "--type", metavar="binary|position|time|duration|text", help="Tell the agent the answer type.")] = None,
    out_file: Annotated[Optional[Path], typer.Option(
        "--out", metavar="FILE", help="Where to save answer, tool trace and token usage "
                                      "(default RUN/query/<timestamp>.json).")] = None,
    as_json: JsonOpt = False,
    *,
    opts: GlobalOptions,
) -> None:
    """Answer a question with a tool-calling LLM agent over the scene graph (config section 'query')."""
    import datetime as dt

    from daaam_cli.artifacts.atomic import write_json_atomic
    from daaam_cli.artifacts.scene_graph_io import scene_graph_path
    from daaam_cli.cli.query_views import print_json, print_query_result, run_dir_of
    from daaam_cli.errors import EndpointError, InputError
    from daaam_cli.query.agent import ANSWER_TYPES, ChatClient, resolve_endpoint, run_agent
    from daaam_cli.query.embedding import query_embedder

    _check_at(at)
    if answer_type is not None and answer_type not in ANSWER_TYPES:
        raise InputError(f"--type '{answer_type}' is unknown; expected one of {', '.join(ANSWER_TYPES)}")
    if not question.strip():
        raise InputError("the question is empty")
    graph, cfg = _memory(run, opts)
    client = ChatClient(resolve_endpoint(cfg.query))  # fails fast when no endpoint is configured
    result = run_agent(graph, question, query_embedder(graph, cfg), cfg.query, at_s=at, expected_type=answer_type,
                       client=client)
    doc = {**result.to_dict(), "producer": f"daaam {__version__}", "scene_graph": str(scene_graph_path(Path(run))),
           "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds")}
    if out_file is None:
        base = run_dir_of(Path(run)) or scene_graph_path(Path(run)).parent
        stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
        out_file = base / "query" / f"{stamp}.json"
    write_json_atomic(out_file, doc)
    if as_json:
        print_json(doc)
    else:
        print_query_result(doc, out_file)
    if result.answer is None:
        raise EndpointError(f"the model gave no final answer within query.max_steps={cfg.query.max_steps} turns "
                            f"(trace saved to {out_file})")


@eval_app.command("navqa")
@command
def eval_navqa(
    questions: Annotated[list[Path], typer.Option(
        "--questions", metavar="FILE_OR_DIR", help="Question JSON ({version, data}) or a folder of them (repeatable).")],
    predictions: Annotated[list[Path], typer.Option(
        "--predictions", metavar="FILE", help="Answers {question_id: answer}; repeat once per seed (pooled over all samples).")],
    protocol: Annotated[str, typer.Option("--protocol", metavar="remembr|daaam", help="Scoring as 'remembr' (minutes) or 'daaam' (seconds).")],
    annotations: Annotated[Optional[Path], typer.Option(
        "--annotations", metavar="CSV", help="NaVQA data.csv / OC-NaVQA CSV: corrected questions and GT positions.")] = None,
    answer_type_given: Annotated[Optional[bool], typer.Option(
        "--answer-type-given/--no-answer-type-given",
        help="The agent was told the annotated answer type (default: daaam yes, remembr no).")] = None,
    temporal_filtering: Annotated[Optional[bool], typer.Option(
        "--temporal-filtering/--no-temporal-filtering",
        help="The answers were made with memory filtered to the question time (recorded; default yes).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics JSON to stdout.")] = False,
    out_file: Annotated[Optional[Path], typer.Option("--out", metavar="FILE", help="Also write the metrics JSON here.")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Score predictions on NaVQA / OC-NaVQA questions (see docs/eval_navqa.md)."""
    from daaam_cli.errors import InputError
    from daaam_cli.evaluate.navqa import PROTOCOLS, ScoringSettings, evaluate_navqa

    if protocol not in PROTOCOLS:
        raise InputError(f"--protocol '{protocol}' is unknown; expected one of {', '.join(PROTOCOLS)}")
    settings = ScoringSettings.for_protocol(protocol, answer_type_given, temporal_filtering)
    doc = evaluate_navqa(list(questions), list(predictions), settings, annotations_path=annotations,
                         producer=f"daaam {__version__}")
    if out_file is not None:
        from daaam_cli.artifacts.atomic import write_json_atomic

        write_json_atomic(out_file, doc)
    if as_json:
        import json

        typer.echo(json.dumps(doc, indent=2))
    else:
        _print_navqa_metrics(doc)
    if out_file is not None:
        from daaam_cli.cli.console import console

        console.print(f"metrics written to {out_file}")


def _print_navqa_metrics(doc: dict) -> None:
    from rich.table import Table

    from daaam_cli.cli.console import out

    def cell(row: dict, metric: str, digits: int = 3) -> str:
        value = row.get(metric)
        return "-" if value is None else f"{value:.{digits}f} (n={row['num_' + metric]})"

    flags = [f"protocol {doc['protocol']}",
             "answer type given" if doc["answer_type_given"] else "answer type not given",
             f"temporal filtering {'on' if doc['temporal_filtering'] else 'off'}",
             f"{doc['num_seeds']} seed{'s' if doc['num_seeds'] != 1 else ''}", "text answers not judged"]
    table = Table(title="NaVQA · " + " · ".join(flags))
    for name in ("bucket", "samples", "question acc", "binary acc", "spatial (m)", "temporal (min)", "missing"):
        table.add_column(name, justify="left" if name == "bucket" else "right")
    for bucket, row in doc["metrics"].items():
        missing = row["num_missing"] + row["num_wrong_type"]
        table.add_row(bucket, str(row["num_questions"]), cell(row, "question_accuracy"), cell(row, "binary_accuracy"),
                      cell(row, "spatial_error", 2), cell(row, "temporal_error", 2), str(missing))
    out.print(table)
    total = doc["metrics"]["ALL"]
    notes = [f"{total[k]} {label}" for k, label in (
        ("num_text_unjudged", "text samples unscored"), ("num_no_ground_truth", "samples without ground truth"),
        ("num_invalid", "invalid answers (remembr: binary not yes/no; daaam: position shape → inf)"),
        ("num_failed", "failed agent calls")) if total[k]]
    if notes:
        out.print("; ".join(notes))


@eval_app.command("memory")
@command
def eval_memory(
    run: Annotated[Path, typer.Argument(help="Run directory, or a scene_graph.json file.")],
    ground_truth: Annotated[Path, typer.Option("--ground-truth", metavar="FILE",
                                               help="Simulator ground_truth.json (`daaam sim`).")],
    match_radius: Annotated[float, typer.Option("--match-radius", metavar="M",
                                                help="Largest object-to-ground-truth distance of a match.")] = 0.5,
    min_visible: Annotated[float, typer.Option("--min-visible", metavar="S",
                                               help="Ground-truth objects visible for less are not counted.")] = 1.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics JSON to stdout.")] = False,
    out_file: Annotated[Optional[Path], typer.Option(
        "--out", metavar="FILE", help="Where to write the metrics JSON (default RUN/eval/memory.json).")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Memory metrics against simulator ground truth (no LLM needed)."""
    import json

    from daaam_cli.artifacts.atomic import write_json_atomic
    from daaam_cli.artifacts.scene_graph_io import load_scene_graph, scene_graph_path
    from daaam_cli.cli.console import console
    from daaam_cli.cli.query_views import print_memory_metrics, run_dir_of
    from daaam_cli.errors import InputError
    from daaam_cli.evaluate.memory import (
        evaluate_memory,
        load_ground_truth,
        load_rooms,
        moved_object_metrics,
        region_metrics,
    )
    from daaam_cli.query.embedding import query_embedder

    graph = load_scene_graph(Path(run))
    cfg = opts.load_config_for(run_dir_of(Path(run)))
    gt = load_ground_truth(ground_truth)
    embed, skipped = None, "the scene graph has no object features"
    if any(o.feature is not None for o in graph.objects):
        try:
            embed = query_embedder(graph, cfg)
        except InputError as exc:  # e.g. features of a text model this daaam cannot run
            skipped = str(exc)
    doc = evaluate_memory(graph, gt, embed, match_radius_m=match_radius, min_visible_s=min_visible)
    doc["regions"] = region_metrics(graph, load_rooms(ground_truth))
    doc["moved_objects"] = moved_object_metrics(graph, gt, match_radius)
    doc = {**doc, "producer": f"daaam {__version__}",
           "inputs": {"scene_graph": str(scene_graph_path(Path(run))), "ground_truth": str(ground_truth)}}
    if out_file is None:
        out_file = (run_dir_of(Path(run)) or scene_graph_path(Path(run)).parent) / "eval" / "memory.json"
    write_json_atomic(out_file, doc)
    if as_json:
        typer.echo(json.dumps(doc, indent=2))
    else:
        print_memory_metrics(doc)
    if embed is None:
        console.print(f"retrieval was not measured: {skipped}")
    console.print(f"metrics written to {out_file}")


@eval_app.command("run")
@command
def eval_run(
    run: Annotated[Path, typer.Argument(help="Run directory, or a scene_graph.json file.")],
    questions: Annotated[Path, typer.Option("--questions", metavar="FILE_OR_DIR",
                                            help="Questions in the NaVQA / OC-NaVQA layout (e.g. `daaam sim`'s "
                                                 "questions.json).")],
    limit: Annotated[Optional[int], typer.Option("--limit", metavar="N", help="Only the first N questions.")] = None,
    answer_type_given: Annotated[bool, typer.Option(
        "--answer-type-given/--no-answer-type-given", help="Tell the agent the annotated answer type (DAAAM).")] = True,
    temporal_filtering: Annotated[bool, typer.Option(
        "--temporal-filtering/--no-temporal-filtering",
        help="Cut the memory to each question's current time (DAAAM).")] = True,
    out_dir: Annotated[Optional[Path], typer.Option(
        "--out", metavar="DIR", help="Output folder (default RUN/eval/run-<timestamp>/).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the metrics JSON to stdout.")] = False,
    *,
    opts: GlobalOptions,
) -> None:
    """Run the agent over a question set and score it with the daaam protocol (see docs/eval_navqa.md)."""
    import datetime as dt
    import json

    from daaam_cli.artifacts.scene_graph_io import load_scene_graph, scene_graph_path
    from daaam_cli.cli.console import console, track
    from daaam_cli.cli.query_views import print_eval_run, run_dir_of
    from daaam_cli.evaluate.agent_run import run_question_set
    from daaam_cli.query.agent import ChatClient, resolve_endpoint
    from daaam_cli.query.embedding import query_embedder

    graph = load_scene_graph(Path(run))
    cfg = opts.load_config_for(run_dir_of(Path(run)))
    client = ChatClient(resolve_endpoint(cfg.query))  # fails fast when no endpoint is configured
    if out_dir is None:
        base = run_dir_of(Path(run)) or scene_graph_path(Path(run)).parent
        out_dir = base / "eval" / f"run-{dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    doc = run_question_set(graph, questions, query_embedder(graph, cfg), cfg.query, out_dir, limit=limit,
                           answer_type_given=answer_type_given, temporal_filtering=temporal_filtering,
                           client=client, producer=f"daaam {__version__}",
                           scene_graph=str(scene_graph_path(Path(run))),
                           progress=lambda items, what, total: track(items, what, total=total))
    if as_json:
        typer.echo(json.dumps(doc, indent=2))
    else:
        _print_navqa_metrics(doc)
        print_eval_run(doc)
    console.print(f"predictions, traces and metrics written to {out_dir}")


# -- utilities --------------------------------------------------------------------------------

@config_app.command("show")
@command
def config_show(*, opts: GlobalOptions) -> None:
    """Print the resolved configuration as YAML."""
    import yaml

    from daaam_cli.cli.console import out
    from daaam_cli.core.config_fields import to_dict

    out.print(yaml.safe_dump(to_dict(opts.load_config()), sort_keys=False), end="")


@config_app.command("keys")
@command
def config_keys(*, opts: GlobalOptions) -> None:
    """List every configuration key with its default and documentation."""
    from rich.table import Table

    from daaam_cli.cli.console import out
    from daaam_cli.config_schema import DaaamConfig
    from daaam_cli.configuration import describe_fields

    table = Table("key", "default", "meaning")
    for key, default, text in describe_fields(DaaamConfig):
        table.add_row(key, default, text)
    out.print(table)


# -- error boundary ---------------------------------------------------------------------------

def main(argv: list[str] | None = None) -> int:
    """Entry point. Known errors → one line on stderr and exit 2; tracebacks only with --debug."""
    from daaam_cli.errors import DaaamError

    args = list(sys.argv[1:] if argv is None else argv)
    from daaam_cli.cli import options

    options.COMMAND_LINE[:] = args
    debug = "--debug" in args or os.environ.get("DAAAM_DEBUG") == "1"
    cmd = typer.main.get_command(app)
    try:
        result = cmd.main(args=args, prog_name="daaam", standalone_mode=False)
        return int(result or 0) if isinstance(result, int) else 0
    except DaaamError as exc:
        from daaam_cli.cli.options import log_failure

        log_failure(str(exc))
        if debug:
            import traceback

            traceback.print_exc()
        from rich.text import Text

        from daaam_cli.cli.console import console

        console.print(Text.assemble(("error: ", "bold red"), str(exc)), soft_wrap=True)
        return exc.exit_code
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except typer.Abort:
        return 130
    except typer.TyperException as exc:  # usage errors (typer vendors click's exceptions)
        if type(exc).__name__ == "NoArgsIsHelpError":
            ctx = getattr(exc, "ctx", None)
            if ctx is not None:
                print(ctx.get_help())
            return 0
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        else:
            print(f"error: {exc}", file=sys.stderr)
        return int(getattr(exc, "exit_code", 2))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: say so, keep the traceback behind --debug and in RUN/run.log
        from daaam_cli.cli.options import log_failure

        log_failure(f"internal error: {type(exc).__name__}: {exc}")
        if debug:
            raise
        print(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
              file=sys.stderr)
        return 1


def entry() -> None:
    # One thread per library unless the user says otherwise: on small machines two threads of
    # OpenMP (open3d integration), OpenBLAS or torch were 4-20x slower under load. Must be set
    # before those libraries are first imported.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    sys.exit(main())
