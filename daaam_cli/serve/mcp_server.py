"""The memory over the Model Context Protocol (the official ``mcp`` SDK, low-level server).

Tools: the five of the paper's appendix B with the schemas of
:func:`daaam_cli.query.agent.tool_schemas` (``with_time``: ``at_s`` on every tool), run by
:meth:`LiveMemory.call`. A result is returned twice, as MCP asks: structured content
``{"results": …}`` (an object, as protocol 2025-11-25 requires) and one text block of JSON
for hosts that read text only. Bad input (unknown tool, wrong types, an unknown region, a time
past the end) is an error *result* with the message, so the model can read it and retry; the
server keeps serving.

Resource ``daaam://summary`` (JSON): the graph's time span, counts and regions.

Transports: stdio (what agent hosts launch; stdout is the protocol, logs go to stderr) and
streamable HTTP at ``http://HOST:PORT/mcp`` (uvicorn).
"""

from __future__ import annotations

import json
import logging
from typing import Any

from daaam_cli.artifacts.atomic import json_default
from daaam_cli.errors import DaaamError
from daaam_cli.serve.memory import LiveMemory

log = logging.getLogger(__name__)
SUMMARY_URI = "daaam://summary"
INSTRUCTIONS = (
    "Spatio-temporal memory of one recording (a DAAAM 4D scene graph): objects with descriptions, positions "
    "(metres, world frame, z up) and observation timelines, regions, and the robot's trajectory. Times are "
    "seconds from the start of the recording; pass at_s to see the memory as it stood then. Read "
    f"{SUMMARY_URI} for the time span and the regions.")


def build_server(memory: LiveMemory) -> Any:
    """The MCP server object over ``memory``."""
    import mcp.types as types
    from mcp import MCPError
    from mcp.server import Server

    from daaam_cli import __version__

    def tools() -> list[Any]:
        return [types.Tool(name=t["function"]["name"], description=t["function"]["description"],
                           input_schema=t["function"]["parameters"]) for t in memory.tool_schemas()]

    schemas = {t.name: t.input_schema for t in tools()}

    def error(message: str) -> Any:
        return types.CallToolResult(content=[types.TextContent(text=message)], is_error=True)

    async def on_list_tools(ctx: Any, params: Any) -> Any:
        return types.ListToolsResult(tools=tools())

    async def on_call_tool(ctx: Any, params: Any) -> Any:
        import anyio

        name, arguments = params.name, params.arguments
        try:
            # embedding a query and searching take milliseconds, but keep the event loop free
            data = await anyio.to_thread.run_sync(memory.call, name, arguments)
        except DaaamError as exc:
            return error(str(exc))
        except Exception as exc:  # noqa: BLE001 - a bug is an error result too; the server keeps serving
            log.exception("tool %s failed", name)
            return error(f"internal error in '{name}': {type(exc).__name__}: {exc}")
        text = json.dumps(data, default=json_default)
        return types.CallToolResult(content=[types.TextContent(text=text)],
                                    structured_content={"results": json.loads(text)})

    async def on_list_resources(ctx: Any, params: Any) -> Any:
        return types.ListResourcesResult(resources=[types.Resource(
            uri=SUMMARY_URI, name="summary", mime_type="application/json",
            description="The scene graph at a glance: time span, counts, regions.")])

    async def on_read_resource(ctx: Any, params: Any) -> Any:
        if str(params.uri) != SUMMARY_URI:
            raise MCPError(code=types.INVALID_PARAMS, message=f"unknown resource {params.uri}; the resource is "
                                                             f"{SUMMARY_URI}")
        return types.ReadResourceResult(contents=[types.TextResourceContents(
            uri=SUMMARY_URI, mime_type="application/json", text=json.dumps(memory.summary(), default=json_default))])

    return Server("daaam", version=__version__, instructions=INSTRUCTIONS, get_tool_input_schema=schemas.get,
                  on_list_tools=on_list_tools, on_call_tool=on_call_tool, on_list_resources=on_list_resources,
                  on_read_resource=on_read_resource)


def make_http_server(memory: LiveMemory, host: str = "127.0.0.1", port: int = 8765) -> Any:
    """A uvicorn server for streamable HTTP at ``/mcp`` (``.run()`` blocks; tests run it on a thread
    and stop it with ``should_exit = True``)."""
    import uvicorn

    app = build_server(memory).streamable_http_app(host=host)
    return uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning"))


def run_mcp(memory: LiveMemory, transport: str, host: str = "127.0.0.1", port: int = 8765) -> None:
    """Serve until stopped (stdin closed, Ctrl-C)."""
    if transport == "http":
        make_http_server(memory, host, port).run()
        return
    import anyio
    from mcp.server.stdio import stdio_server

    async def main() -> None:
        server = build_server(memory)
        async with stdio_server() as (read_stream, write_stream):
            await server.run(read_stream, write_stream, server.create_initialization_options())

    anyio.run(main)
