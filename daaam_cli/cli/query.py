"""Commands that query the memory: the agent tools and the ``daaam query`` agent."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from daaam_cli import __version__
from daaam_cli.cli.options import GlobalOptions, command

query_app = typer.Typer()

QUERY = "Querying the memory"

RunArg = Annotated[Path, typer.Argument(help="Run directory, or a scene_graph.json file.")]
AtOpt = Annotated[Optional[float], typer.Option(
    "--at", metavar="SECONDS", help="See only what had been observed by then (seconds from start).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print the results as JSON on stdout.")]
ServerOpt = Annotated[Optional[str], typer.Option(
    "--server", metavar="URL", help="Use the memory of a running `daaam serve RUN --transport rest` (e.g. "
                                    "http://127.0.0.1:8765) instead of loading RUN's graph; RUN still gives the "
                                    "config and where outputs go.")]


def _memory(run: Path, opts: GlobalOptions) -> tuple:
    """(graph, config) of RUN or of a scene_graph.json file."""
    from daaam_cli.artifacts.scene_graph_io import load_scene_graph
    from daaam_cli.cli.query_views import run_dir_of

    return load_scene_graph(Path(run)), opts.load_config_for(run_dir_of(Path(run)))


def _check_at(at: Optional[float]) -> None:
    from daaam_cli.errors import InputError

    if at is not None and not at >= 0:
        raise InputError(f"--at must be seconds from the start of the recording (>= 0), found {at}")


@query_app.command(rich_help_panel=QUERY)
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


@query_app.command("fragments-in-radius", rich_help_panel=QUERY)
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


@query_app.command(rich_help_panel=QUERY)
@command
def regions(run: RunArg, at: AtOpt = None, as_json: JsonOpt = False, *, opts: GlobalOptions) -> None:
    """Region summaries with entry/exit times and positions (agent tool region_information)."""
    from daaam_cli.cli.query_views import print_json, print_regions
    from daaam_cli.query import tools

    _check_at(at)
    graph, _ = _memory(run, opts)
    results = tools.region_information(graph, at_s=at)
    print_json(results) if as_json else print_regions(results, at)


@query_app.command("objects-in-region", rich_help_panel=QUERY)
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


@query_app.command(rich_help_panel=QUERY)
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


@query_app.command(rich_help_panel=QUERY)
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
    server: ServerOpt = None,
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
    if server is not None:  # the memory a running `daaam serve --transport rest` holds
        from daaam_cli.serve.client import RemoteMemory

        cfg = opts.load_config_for(run_dir_of(Path(run)))
        memory = RemoteMemory(server)
        embed, where = None, f"{server} ({memory.scene_graph})"
    else:
        memory, cfg = _memory(run, opts)
        embed, where = query_embedder(memory, cfg), str(scene_graph_path(Path(run)))
    client = ChatClient(resolve_endpoint(cfg.query))  # fails fast when no endpoint is configured
    result = run_agent(memory, question, embed, cfg.query, at_s=at, expected_type=answer_type, client=client)
    doc = {**result.to_dict(), "producer": f"daaam {__version__}", "scene_graph": where,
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
