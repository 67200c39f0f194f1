"""`daaam serve`: the memory of a real sim run over MCP (stdio and streamable HTTP, through the
SDK's client) and plain HTTP JSON; results equal the CLI's --json output; bad input is answered
and the server keeps serving; a replaced scene_graph.json is swapped in without a failed call."""

from __future__ import annotations

import json
import os
import shutil
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from fake_llm_server import FakeLLMServer, answer, tool_call

mcp = pytest.importorskip("mcp", reason="daaam serve's MCP transports need the 'mcp' extra")
anyio = pytest.importorskip("anyio")

TOOLS = ["semantic_search", "fragments_in_radius", "region_information", "objects_in_region", "agent_trajectory"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from daaam_cli.cli.main import main

    work = tmp_path_factory.mktemp("serve")
    assert main(["sim", "--out", str(work / "sim"), "--preset", "small", "--max-frames", "80"]) == 0
    assert main(["run", str(work / "sim" / "recording.mcap"), "--out", str(work / "run")]) == 0
    return work / "run"


def _graph(run: Path) -> dict:
    return json.loads((run / "export" / "scene_graph.json").read_text())


def _cases(run: Path) -> list[tuple[str, dict, list[str]]]:
    """(tool, arguments, the CLI command giving the same result with --json)."""
    g = _graph(run)
    assert g["objects"] and g["regions"], "the sim run has objects and regions"
    p = g["objects"][0]["position_xyz"]
    region = g["regions"][0]["id"]
    end = g["agent"][-1]["t_s"] if isinstance(g["agent"], list) else 5.0
    return [
        ("semantic_search", {"query": "a red chair", "top_k": 3}, ["search", run, "a red chair", "--top-k", "3"]),
        ("semantic_search", {"query": "a table", "at_s": 3.0}, ["search", run, "a table", "--at", "3"]),
        ("fragments_in_radius", {"position": p, "radius": 2.5},
         ["fragments-in-radius", run, "--position", *map(str, p), "--radius", "2.5"]),
        ("region_information", {}, ["regions", run]),
        ("region_information", {"at_s": 2.0}, ["regions", run, "--at", "2"]),
        ("objects_in_region", {"region_id": region, "query": "a chair", "top_k": 5},
         ["objects-in-region", run, str(region), "a chair", "--top-k", "5"]),
        ("agent_trajectory", {"start_s": 0.0, "end_s": min(end, 6.0), "num_poses": 4},
         ["trajectory", run, "--start", "0", "--end", str(min(end, 6.0)), "--num", "4"]),
    ]


def _cli_json(daaam, args) -> object:
    rc, out, err = daaam(*args, "--json")
    assert rc == 0, err
    return json.loads(out)


BAD = [("no_such_tool", {}, "unknown tool 'no_such_tool'"),
       ("semantic_search", {"query": 5}, "is not of type 'string'"),
       ("semantic_search", {"query": "x", "colour": "red"}, "'colour' was unexpected"),
       ("objects_in_region", {"region_id": 999, "query": "a chair"}, "region 999 does not exist"),
       ("region_information", {"at_s": 1e6}, "past the end of the recording")]


async def _exercise(target, cases, expected) -> dict:
    """List, read, call every case and every bad input through the SDK's client."""
    from mcp import Client

    from daaam_cli.query.agent import tool_schemas

    seen: dict = {"results": [], "errors": []}
    async with Client(target, read_timeout_seconds=120) as client:
        listed = (await client.list_tools()).tools
        seen["tools"] = {t.name: t.input_schema for t in listed}
        want = {t["function"]["name"]: t["function"]["parameters"] for t in tool_schemas(with_time=True)}
        assert seen["tools"] == want
        summary = json.loads((await client.read_resource("daaam://summary")).contents[0].text)
        seen["summary"] = summary
        for name, args, _ in cases:
            r = await client.call_tool(name, args)
            assert not r.is_error, r.content
            assert json.loads(r.content[0].text) == r.structured_content["results"]
            seen["results"].append(r.structured_content["results"])
        for name, args, message in BAD:
            r = await client.call_tool(name, args)
            assert r.is_error and message in r.content[0].text, (name, args, r.content)
            seen["errors"].append(r.content[0].text)
        again = await client.call_tool(*cases[0][:2])  # still serving after the bad calls
        assert not again.is_error and again.structured_content["results"] == expected[0]
    return seen


def test_mcp_over_stdio_lists_the_five_tools_and_answers_as_the_cli(run, daaam):
    from mcp import StdioServerParameters

    cases = _cases(run)
    expected = [_cli_json(daaam, cli) for _, _, cli in cases]
    params = StdioServerParameters(command=sys.executable, args=["-m", "daaam_cli", "serve", str(run)],
                                   env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    seen = anyio.run(_exercise, params, cases, expected)
    assert sorted(seen["tools"]) == sorted(TOOLS)
    for props in seen["tools"].values():
        assert props["properties"]["at_s"]["type"] == "number"  # temporal filtering on every tool
    assert seen["results"] == expected
    assert seen["summary"]["counts"]["objects"] == len(_graph(run)["objects"])
    assert seen["summary"]["time_span_s"][1] > 0 and seen["summary"]["regions"]


def test_mcp_over_http_on_localhost(run, daaam):
    from daaam_cli.configuration import load_config
    from daaam_cli.serve.mcp_server import make_http_server
    from daaam_cli.serve.memory import LiveMemory

    memory = LiveMemory(run, load_config())
    server = make_http_server(memory, "127.0.0.1", _free_port())
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    t0 = time.monotonic()
    while not server.started:
        assert thread.is_alive() and time.monotonic() - t0 < 30, "the MCP HTTP server did not start"
        time.sleep(0.05)
    try:
        cases = _cases(run)
        expected = [_cli_json(daaam, cli) for _, _, cli in cases]
        port = server.config.port
        seen = anyio.run(_exercise, f"http://127.0.0.1:{port}/mcp", cases, expected)
        assert seen["results"] == expected
    finally:
        server.should_exit = True
        thread.join(timeout=15)
    assert not thread.is_alive()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _http(method: str, url: str, body: object = None) -> tuple[int, dict]:
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    req = urllib.request.Request(url, data=data, method=method, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=60) as resp:
            return resp.status, json.loads(resp.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


@pytest.fixture
def rest(run, tmp_path):
    """A REST server over a copy of the run (the reload test replaces its graph)."""
    from daaam_cli.configuration import load_config
    from daaam_cli.serve.memory import LiveMemory
    from daaam_cli.serve.rest import serve_rest_in_thread

    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    memory = LiveMemory(copy, load_config())
    server, url = serve_rest_in_thread(memory)
    yield copy, memory, url
    server.shutdown()
    server.server_close()


def test_rest_answers_as_the_cli_and_bad_input_keeps_it_serving(rest, daaam):
    run, memory, url = rest
    status, health = _http("GET", url + "/health")
    assert status == 200 and health["status"] == "ok" and health["objects"] == len(_graph(run)["objects"])
    status, listed = _http("GET", url + "/tools")
    assert [t["name"] for t in listed["tools"]] == TOOLS
    for name, args, cli in _cases(run):
        status, body = _http("POST", f"{url}/tools/{name}", args)
        assert status == 200, body
        assert body["result"] == _cli_json(daaam, cli)
    for name, args, message in BAD:
        status, body = _http("POST", f"{url}/tools/{name}", args)
        assert status in (400, 404) and message in body["error"], (name, body)
    assert _http("POST", url + "/tools/semantic_search", b"{not json")[0] == 400
    assert _http("GET", url + "/nowhere")[0] == 404
    assert _http("GET", url + "/health")[0] == 200


def test_a_replaced_scene_graph_is_swapped_in_between_calls_and_a_broken_one_is_kept_out(rest):
    from daaam_cli.artifacts.atomic import write_json_atomic

    run, memory, url = rest
    path = memory.path
    doc = json.loads(path.read_text())
    failures: list = []
    counts: list[int] = []
    stop = threading.Event()

    def hammer() -> None:
        while not stop.is_set():
            status, body = _http("POST", url + "/tools/fragments_in_radius", {"position": [0, 0, 0], "radius": 100})
            if status != 200:
                failures.append(body)
            else:
                counts.append(len(body["result"]))

    threads = [threading.Thread(target=hammer) for _ in range(2)]
    for t in threads:
        t.start()
    try:
        time.sleep(0.3)
        smaller = {**doc, "objects": doc["objects"][:1]}
        write_json_atomic(path, smaller)  # a rerun replaces the file
        t0 = time.monotonic()
        while _http("GET", url + "/health")[1]["objects"] != 1:
            assert time.monotonic() - t0 < 10, "the new graph was not swapped in"
            time.sleep(0.05)
        time.sleep(0.3)
        path.write_text(json.dumps(doc)[:500])  # a writer that does not replace atomically: half a file
        time.sleep(0.3)
    finally:
        stop.set()
        for t in threads:
            t.join()
    assert not failures, failures[:3]
    assert counts and set(counts) <= {len(doc["objects"]), 1} and counts[-1] == 1
    status, health = _http("GET", url + "/health")
    assert health["objects"] == 1 and health["reloads"] == 1
    assert "scene_graph.json" in health["reload_error"] and "not valid JSON" in health["reload_error"]
    write_json_atomic(path, doc)  # a good file again clears the error
    assert _http("GET", url + "/health")[1]["objects"] == len(doc["objects"])
    assert _http("GET", url + "/health")[1]["reload_error"] is None


def test_query_and_eval_run_use_a_running_server(rest, run, daaam, tmp_path, monkeypatch):
    questions = run.parent / "sim" / "questions.json"
    run, memory, url = rest
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    g = _graph(run)
    script = [tool_call("semantic_search", {"query": "a red chair", "extra_junk": 1}),
              tool_call("region_information", {}),
              answer("position", g["objects"][0]["position_xyz"], "seen there")]
    docs = []
    for extra in ([], ["--server", url]):
        with FakeLLMServer(list(script)) as llm:
            out = tmp_path / f"answer{len(docs)}.json"
            rc, _, err = daaam("query", run, "Where is the red chair?", "--at", "4", "--type", "position", "--out", out,
                               "--set", f"query.base_url={llm.base_url}", "--set", "query.model=m", *extra)
            assert rc == 0, err
            docs.append((json.loads(out.read_text()), llm.requests[0]["messages"][1]["content"]))
    (local, local_prompt), (remote, remote_prompt) = docs
    assert remote_prompt == local_prompt  # the same current time and robot position
    assert [e.get("result") for e in remote["trace"]] == [e.get("result") for e in local["trace"]]
    assert url in remote["scene_graph"]
    with FakeLLMServer([answer("binary", "yes"), answer("binary", "yes")]) as llm:
        rc, out, err = daaam("eval", "run", run, "--questions", questions, "--limit", "1", "--server", url,
                             "--set", f"query.base_url={llm.base_url}", "--set", "query.model=m", "--json")
    assert rc == 0, err
    assert json.loads(out)["run"]["num_questions"] == 1


def test_missing_server_is_one_line(daaam, tmp_path, run):
    rc, _, err = daaam("query", run, "Where is it?", "--server", "http://127.0.0.1:9", "--set",
                       "query.base_url=http://127.0.0.1:9", "--set", "query.model=m")
    assert rc == 2 and "no daaam server at http://127.0.0.1:9" in err and "Traceback" not in err
