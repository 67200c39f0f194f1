"""``daaam sweep``: recordings × configuration variants, on make (default) or Ray."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from daaam_cli.cli.options import GlobalOptions, command

sweep_app = typer.Typer()

ENGINES = ("make", "ray")


@sweep_app.command(rich_help_panel="Evaluation")
@command
def sweep(
    spec: Annotated[Path, typer.Argument(help="Sweep file (YAML, see configs/sweeps/), or with --report a sweep "
                                              "folder.")],
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="Sweep folder (runs, logs, results).")] = None,
    engine: Annotated[str, typer.Option("--engine", metavar="make|ray", help="make (this machine) or ray.")] = "make",
    jobs: Annotated[int, typer.Option("--jobs", "-j", min=1, help="make: runs at once.")] = 1,
    address: Annotated[Optional[str], typer.Option(
        "--address", help="ray: the cluster to join (ray start --head prints it); default: a local instance.")] = None,
    report: Annotated[bool, typer.Option("--report", help="Print the results table of a sweep folder.")] = False,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Check the sweep and write DIR/Makefile; run nothing.")]
    = False,
    *,
    opts: GlobalOptions,
) -> None:
    """Run a dataset × configuration matrix; results in DIR/results.parquet, .csv and .png."""
    from daaam_cli.cli.console import console
    from daaam_cli.errors import InputError

    if report:
        from daaam_cli.sweep.results import read_results

        _print_table(read_results(spec))
        return
    if engine not in ENGINES:
        raise InputError(f"--engine '{engine}' is unknown; expected one of {', '.join(ENGINES)}")
    if out is None:
        raise InputError("--out DIR is required: the folder for the sweep's runs and results")
    from daaam_cli.sweep.plan import all_steps, write_makefile
    from daaam_cli.sweep.spec import load_sweep

    plan = load_sweep(spec)  # every check before anything runs
    if engine == "ray":
        from daaam_cli.models.extras import require

        require("ray", "daaam sweep --engine ray")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sims, runs = all_steps(plan, out.resolve())
    makefile = write_makefile(plan, out.resolve())
    console.print(f"sweep: {len(plan.recordings)} recordings × {len(plan.variants)} variants = {len(runs)} runs "
                  f"→ {out} ({makefile.name}: make -C {out} -k -j N)")
    if dry_run:
        return
    if engine == "make":
        from daaam_cli.sweep.engines import run_make

        run_make(out.resolve(), jobs)
    else:
        from daaam_cli.sweep.engines import run_ray

        run_ray(out.resolve(), sims, runs, plan.resources, address, console)
    from daaam_cli.sweep.results import collect, write_results

    rows = collect(plan, out.resolve(), runs)
    write_results(rows, out.resolve())
    _print_table(rows)
    failures = [(r["run"], r["failed_step"], r["log"]) for r in rows if r["status"] != "ok"]
    console.print(f"results: {out / 'results.parquet'}, {out / 'results.csv'}, {out / 'results.png'}")
    if failures:
        for name, step, log in failures:
            console.print(f"[red]✗[/] {name}: {step} failed, see {log}")
        raise typer.Exit(1)


def _print_table(rows: list[dict]) -> None:
    from rich.table import Column, Table

    from daaam_cli.cli.console import out

    shown = [("recall", True, "recall"), ("precision", True, "prec."), ("position_error_median_m", False, "pos m"),
             ("retrieval_top5", True, "top-5"), ("objects", False, "objs"), ("frames_per_s", False, "fps")]
    table = Table(Column("run", no_wrap=True), "status", *[h for _, _, h in shown])
    for r in rows:
        cells = []
        for key, pct, _ in shown:
            v = r.get(key)
            cells.append("-" if v is None else (f"{100 * v:.1f}%" if pct else (f"{v:.3g}" if isinstance(v, float)
                                                                                else str(v))))
        table.add_row(r["run"], r["status"] if r["status"] == "ok" else f"{r['status']} ({r['failed_step']})", *cells)
    out.print(table)
