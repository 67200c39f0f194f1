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
def map_(run: Annotated[Path, typer.Argument(help="Run directory.")], *, opts: GlobalOptions) -> None:
    """Segment, track and lift fragments to 3D; background volume; traversability places."""
    _not_built("map")


@app.command(rich_help_panel=PIPELINE)
@command
def describe(run: Annotated[Path, typer.Argument(help="Run directory.")], *, opts: GlobalOptions) -> None:
    """Frame selection per window, batched localized captioning, embeddings."""
    _not_built("describe")


@app.command(rich_help_panel=PIPELINE)
@command
def optimize(run: Annotated[Path, typer.Argument(help="Run directory.")], *, opts: GlobalOptions) -> None:
    """Factor-graph optimisation of node positions and reconciliation of fragments."""
    _not_built("optimize")


@app.command(rich_help_panel=PIPELINE)
@command
def cluster(run: Annotated[Path, typer.Argument(help="Run directory.")], *, opts: GlobalOptions) -> None:
    """Regions from the places graph, objects to regions, region summaries."""
    _not_built("cluster")


@app.command(rich_help_panel=PIPELINE)
@command
def export(
    run: Annotated[Path, typer.Argument(help="Run directory.")],
    formats: Annotated[Optional[list[str]], typer.Option("--format", help="json, graphml, spark-dsg, png.")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Write the scene graph as JSON, GraphML, Spark-DSG and a top-down picture."""
    _not_built("export")


@app.command(rich_help_panel=PIPELINE)
@command
def run(
    src: Annotated[Path, typer.Argument(help="Recording or dataset folder.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run directory.")],
    *,
    opts: GlobalOptions,
) -> None:
    """All stages in batch: ingest → map → describe → optimize → cluster → export."""
    _not_built("run")


@app.command(rich_help_panel=PIPELINE)
@command
def realtime(
    src: Annotated[Path, typer.Argument(help="Recording to replay at its sensor rate.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Run directory.")],
    *,
    opts: GlobalOptions,
) -> None:
    """All stages chained through in-process queues at the sensor rate."""
    _not_built("realtime")


@app.command(rich_help_panel="Data")
@command
def sim(
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder.")],
    *,
    opts: GlobalOptions,
) -> None:
    """Render a synthetic RGB-D recording with full ground truth and questions."""
    _not_built("sim")


# -- querying ---------------------------------------------------------------------------------

@app.command(rich_help_panel=QUERY)
@command
def search(
    run: Annotated[Path, typer.Argument(help="Run directory.")],
    text: Annotated[str, typer.Argument(help="What to look for.")],
    *,
    opts: GlobalOptions,
) -> None:
    """Semantic search over object descriptions (agent tool)."""
    _not_built("search")


@app.command(rich_help_panel=QUERY)
@command
def query(
    run: Annotated[Path, typer.Argument(help="Run directory.")],
    question: Annotated[str, typer.Argument(help="Question for the agent.")],
    *,
    opts: GlobalOptions,
) -> None:
    """Answer a question with a tool-calling LLM agent over the scene graph."""
    _not_built("query")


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
def eval_memory(run: Annotated[Path, typer.Argument(help="Run directory.")], *, opts: GlobalOptions) -> None:
    """Memory metrics against simulator ground truth (no LLM needed)."""
    _not_built("eval memory")


@eval_app.command("run")
@command
def eval_run(run: Annotated[Path, typer.Argument(help="Run directory.")], *, opts: GlobalOptions) -> None:
    """Run the agent over a question set and score it."""
    _not_built("eval run")


# -- utilities --------------------------------------------------------------------------------

@config_app.command("show")
@command
def config_show(*, opts: GlobalOptions) -> None:
    """Print the resolved configuration as YAML."""
    import yaml

    from daaam_cli.cli.console import out
    from daaam_cli.configuration import to_dict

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
    debug = "--debug" in args or os.environ.get("DAAAM_DEBUG") == "1"
    cmd = typer.main.get_command(app)
    try:
        result = cmd.main(args=args, prog_name="daaam", standalone_mode=False)
        return int(result or 0) if isinstance(result, int) else 0
    except DaaamError as exc:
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
    except Exception as exc:  # a bug: say so, keep the traceback behind --debug
        if debug:
            raise
        print(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)",
              file=sys.stderr)
        return 1


def entry() -> None:
    sys.exit(main())
