"""``daaam serve``: the memory as a long-lived service for agents (MCP, or plain HTTP JSON)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from daaam_cli.cli.options import GlobalOptions, command

serve_app = typer.Typer()

TRANSPORTS = ("stdio", "http", "rest")


@serve_app.command(rich_help_panel="Querying the memory")
@command
def serve(
    run: Annotated[Path, typer.Argument(help="Run directory, or a scene_graph.json file.")],
    transport: Annotated[str, typer.Option(
        "--transport", metavar="stdio|http|rest",
        help="stdio: MCP over stdin/stdout (what agent hosts launch); http: MCP streamable HTTP at "
             "http://HOST:PORT/mcp; rest: plain JSON, POST /tools/<name>, GET /health.")] = "stdio",
    host: Annotated[str, typer.Option("--host", help="Address to listen on (http, rest).")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", min=0, max=65535, help="Port (http, rest; 0: any free one).")] = 8765,
    *,
    opts: GlobalOptions,
) -> None:
    """Serve the scene graph's agent tools to MCP clients and scripts; a replaced
    scene_graph.json is swapped in between calls."""
    import logging

    from daaam_cli.cli.console import console
    from daaam_cli.cli.query_views import run_dir_of
    from daaam_cli.errors import InputError
    from daaam_cli.serve.memory import LiveMemory

    if transport not in TRANSPORTS:
        raise InputError(f"--transport '{transport}' is unknown; expected one of {', '.join(TRANSPORTS)}")
    if transport == "stdio" or transport == "http":
        from daaam_cli.models.extras import require

        require("mcp", "daaam serve --transport " + transport)
    memory = LiveMemory(run, opts.load_config_for(run_dir_of(Path(run))))
    memory.warm_up()
    log = logging.getLogger("daaam")
    summary = memory.summary()
    what = (f"{summary['counts']['objects']} objects, {summary['counts']['regions']} regions, "
            f"{summary['time_span_s'][1]:.1f} s from {memory.path}")
    if transport == "rest":
        from daaam_cli.serve.rest import make_rest_server

        server = make_rest_server(memory, host, port)
        h, p = server.server_address[:2]
        console.print(f"serving {what} on http://{h}:{p} (POST /tools/<name>, GET /health); Ctrl-C stops")
        try:
            server.serve_forever()
        finally:
            server.server_close()
        return
    from daaam_cli.serve.mcp_server import run_mcp

    if transport == "http":
        console.print(f"serving {what} over MCP at http://{host}:{port}/mcp; Ctrl-C stops")
    else:
        log.info("serving %s over MCP on stdio", what)
    run_mcp(memory, transport, host, port)
