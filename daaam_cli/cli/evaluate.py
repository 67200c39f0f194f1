"""The ``daaam eval`` group: NaVQA scoring, agent runs over question sets, memory metrics."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from daaam_cli import __version__
from daaam_cli.cli.options import GlobalOptions, command
from daaam_cli.cli.query import ServerOpt

eval_app = typer.Typer(help="Score answers and memories: NaVQA / OC-NaVQA, agent runs, memory metrics.",
                       no_args_is_help=True)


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
    from daaam_cli.evaluate.longterm import load_events, longterm_metrics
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
    events, duration_s = load_events(ground_truth)
    if duration_s is None:  # the memory's own end: its last sighting
        duration_s = max((o.last_seen_s for o in graph.objects), default=0.0)
    doc["longterm"] = longterm_metrics(graph, gt, events, duration_s, min_visible_s=min_visible)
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
    server: ServerOpt = None,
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

    cfg = opts.load_config_for(run_dir_of(Path(run)))
    if server is not None:  # the memory a running `daaam serve --transport rest` holds
        from daaam_cli.serve.client import RemoteMemory

        graph: Any = RemoteMemory(server)
        embed, where = None, f"{server} ({graph.scene_graph})"
    else:
        graph = load_scene_graph(Path(run))
        embed, where = query_embedder(graph, cfg), str(scene_graph_path(Path(run)))
    client = ChatClient(resolve_endpoint(cfg.query))  # fails fast when no endpoint is configured
    if out_dir is None:
        base = run_dir_of(Path(run)) or scene_graph_path(Path(run)).parent
        out_dir = base / "eval" / f"run-{dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    doc = run_question_set(graph, questions, embed, cfg.query, out_dir, limit=limit,
                           answer_type_given=answer_type_given, temporal_filtering=temporal_filtering,
                           client=client, producer=f"daaam {__version__}",
                           scene_graph=where,
                           progress=lambda items, what, total: track(items, what, total=total))
    if as_json:
        typer.echo(json.dumps(doc, indent=2))
    else:
        _print_navqa_metrics(doc)
        print_eval_run(doc)
    console.print(f"predictions, traces and metrics written to {out_dir}")
