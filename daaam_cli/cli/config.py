"""The ``daaam config`` group: show and list configuration."""

from __future__ import annotations

import typer

from daaam_cli.cli.options import GlobalOptions, command

config_app = typer.Typer(help="Show and check configuration.", no_args_is_help=True)


@config_app.command("show")
@command
def config_show(*, opts: GlobalOptions) -> None:
    """Print the resolved configuration as YAML."""
    import yaml

    from daaam_cli.cli.console import out
    from daaam_cli.core.config_fields import to_dict

    out.print(yaml.safe_dump(to_dict(opts.load_config()), sort_keys=False), end="")


@config_app.command("defaults")
@command
def config_defaults(*, opts: GlobalOptions) -> None:
    """Print every key with its default and documentation, as YAML (the packaged default.yaml)."""
    from daaam_cli.cli.console import out
    from daaam_cli.configuration import defaults_yaml

    out.file.write(defaults_yaml())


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
