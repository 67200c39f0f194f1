"""The ``daaam models`` group: the known model weights, where they are, fetching and checking them."""

from __future__ import annotations

from typing import Annotated, Optional

import typer

from daaam_cli.cli.options import GlobalOptions, command

models_app = typer.Typer(help="Model weights: list, locate, fetch and verify them.", no_args_is_help=True)
NameArg = Annotated[str, typer.Argument(help="Model name (see `daaam models list`).", metavar="NAME")]


@models_app.command("list")
@command
def models_list(*, opts: GlobalOptions) -> None:
    """The known weights, their licence and where each was found (or that it is missing)."""
    from rich.table import Table

    from daaam_cli.cli.console import out
    from daaam_cli.errors import ModelFileError
    from daaam_cli.models import files

    table = Table("name", "file", "size", "licence", "for", "found at")
    for entry in files.MODEL_FILES.values():
        try:
            where = str(files.locate(entry.name))
        except ModelFileError:
            where = "missing: daaam models fetch " + entry.name
        table.add_row(entry.name, entry.file_name, f"{entry.size_bytes / 1e6:.1f} MB", entry.licence, entry.purpose,
                      where)
    out.print(table)
    out.print("Looked up in: " + ", ".join(str(d) for d in files.search_dirs()))


@models_app.command("path")
@command
def models_path(name: NameArg, *, opts: GlobalOptions) -> None:
    """Print the path of model NAME's file (exit 2 when it is not found)."""
    from daaam_cli.cli.console import out
    from daaam_cli.models import files

    out.print(str(files.locate(name)))


@models_app.command("fetch")
@command
def models_fetch(name: NameArg, folder: Annotated[Optional[str], typer.Option(  # noqa: UP045 (typer)
        "--dir", help="Folder to put the file in (default: the user cache folder).")] = None, *,
        opts: GlobalOptions) -> None:
    """Download model NAME from its upstream release, check its sha256 and store it."""
    from pathlib import Path

    from daaam_cli.cli.console import out
    from daaam_cli.models import files

    path = files.fetch(name, Path(folder) if folder else None)
    out.print(f"{name}: {path}")


@models_app.command("verify")
@command
def models_verify(name: Annotated[Optional[str], typer.Argument(  # noqa: UP045 (typer)
        help="Model name; all known models when omitted.", metavar="[NAME]")] = None, *, opts: GlobalOptions) -> None:
    """Check the size and sha256 of model files, and that they load."""
    from daaam_cli.cli.console import out
    from daaam_cli.errors import ModelFileError
    from daaam_cli.models import files
    from daaam_cli.models.registry import model_loader

    names = [name] if name else list(files.MODEL_FILES)
    bad = []
    for n in names:
        files.known(n)
        result = files.verify(n, loader=model_loader(n))
        if result.ok:
            out.print(f"ok  {n}: {result.path} ({result.size_bytes:,} bytes, sha256 matches, loads)")
        else:
            bad.append(f"{n}: {result.problem}")
    if bad:
        raise ModelFileError("; ".join(bad))
