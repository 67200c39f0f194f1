"""Query latency of ``daaam serve`` against the bare tool function, and against one process per query.

For scene graphs of 1k and 10k objects (random unit MiniLM-sized features, as
``bench_search.py``), written as a run folder and served by :class:`LiveMemory`:

- ``bare``: :func:`semantic_search` called in this process with a reused index and the loaded
  text model (the floor: embedding the query + the search);
- ``rest``: ``POST /tools/semantic_search`` to ``daaam serve --transport rest`` on 127.0.0.1
  (in this process, on its own thread; one HTTP connection per call, as a script makes);
- ``mcp``: ``tools/call`` through the MCP SDK's client over streamable HTTP, one session;

median and p95 milliseconds per query over ``--queries`` different queries, and the server's
median as a ratio of the bare call. Then ``cli``: one ``daaam search`` process per query on the
1k graph (``--cli-queries`` of them), the cost the server removes. Target (issue): server median
≤ 20 ms at 10k objects.

    .venv/bin/python benchmarks/bench_serve.py [--sizes 1000,10000] [--queries 200] [--cli-queries 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

WORDS = ["red", "blue", "white", "black", "wooden", "small", "tall", "round", "metal", "plastic"]
THINGS = ["mug", "chair", "table", "lamp", "book", "plant", "monitor", "bottle", "sofa", "box"]
FEATURE_MODELS = {"text_backend": "minilm", "text_dim": 384, "image_backend": "none", "image_dim": 0, "dim": 384}


def queries(n: int) -> list[str]:
    return [f"a {WORDS[i % len(WORDS)]} {THINGS[(i // len(WORDS)) % len(THINGS)]} near {THINGS[i % 7]}"
            for i in range(n)]


def stats(ms: list[float]) -> tuple[float, float]:
    ms = sorted(ms)
    return statistics.median(ms), ms[min(len(ms) - 1, int(round(0.95 * (len(ms) - 1))))]


def post(url: str, body: dict) -> dict:
    req = urllib.request.Request(url, data=json.dumps(body).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as resp:
        return json.loads(resp.read())


def bench_size(n: int, qs: list[str], work: Path) -> dict[str, tuple[float, float]]:
    import anyio
    import numpy as np
    from bench_search import make_graph

    from daaam_cli.artifacts.scene_graph_io import save_scene_graph
    from daaam_cli.configuration import load_config
    from daaam_cli.query import tools
    from daaam_cli.serve.mcp_server import make_http_server
    from daaam_cli.serve.memory import LiveMemory
    from daaam_cli.serve.rest import serve_rest_in_thread

    graph = make_graph(n, np.random.default_rng(n))
    graph.feature_models = dict(FEATURE_MODELS)
    run = work / f"run{n}"
    save_scene_graph(graph, run / "cluster" / "scene_graph.json")
    memory = LiveMemory(run, load_config())
    memory.warm_up()
    out: dict[str, tuple[float, float]] = {}

    snap = memory.snapshot
    times = []
    for q in qs:
        t0 = time.perf_counter()
        tools.semantic_search(snap.graph, q, memory._embedder, top_k=10, index=snap.toolbox.index)
        times.append((time.perf_counter() - t0) * 1e3)
    out["bare"] = stats(times)

    server, url = serve_rest_in_thread(memory)
    try:
        post(url + "/tools/semantic_search", {"query": "warm up"})
        memory._cache.clear()
        for key in ("rest", "rest again"):  # distinct queries, then the same ones again (embeddings cached)
            times = []
            for q in qs:
                t0 = time.perf_counter()
                post(url + "/tools/semantic_search", {"query": q, "top_k": 10})
                times.append((time.perf_counter() - t0) * 1e3)
            out[key] = stats(times)
    finally:
        server.shutdown()
        server.server_close()

    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    http = make_http_server(memory, "127.0.0.1", port)
    thread = threading.Thread(target=http.run, daemon=True)
    thread.start()
    while not http.started:
        time.sleep(0.05)

    async def over_mcp() -> list[float]:
        from mcp import Client

        spent = []
        async with Client(f"http://127.0.0.1:{port}/mcp", read_timeout_seconds=60) as client:
            await client.call_tool("semantic_search", {"query": "warm up again"})
            for q in qs:
                t0 = time.perf_counter()
                r = await client.call_tool("semantic_search", {"query": q, "top_k": 10})
                spent.append((time.perf_counter() - t0) * 1e3)
                assert not r.is_error
        return spent

    memory._cache.clear()
    try:
        out["mcp"] = stats(anyio.run(over_mcp))
    finally:
        http.should_exit = True
        thread.join(timeout=15)
    return out


def bench_cli(run: Path, qs: list[str]) -> tuple[float, float]:
    exe = Path(sys.executable).with_name("daaam")
    times = []
    for q in qs:
        t0 = time.perf_counter()
        subprocess.run([str(exe), "search", str(run), q, "--json"], check=True, capture_output=True)
        times.append((time.perf_counter() - t0) * 1e3)
    return stats(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,10000")
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--cli-queries", type=int, default=3)
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    qs = queries(args.queries)
    with tempfile.TemporaryDirectory(prefix="daaam_bench_serve_") as tmp:
        rows = {n: bench_size(n, qs, Path(tmp)) for n in sizes}
        print(f"\nsemantic_search latency, ms (median / p95 over {len(qs)} queries; top_k 10)")
        print(f"{'objects':>8} {'bare':>15} {'rest':>15} {'mcp http':>15} {'rest again':>15} {'rest/bare':>10} "
              f"{'mcp/bare':>9} {'again/bare':>10}")
        for n, r in rows.items():
            cells = " ".join(f"{r[k][0]:7.2f} /{r[k][1]:6.2f}" for k in ("bare", "rest", "mcp", "rest again"))
            print(f"{n:>8} {cells} {r['rest'][0] / r['bare'][0]:10.2f} {r['mcp'][0] / r['bare'][0]:9.2f} "
                  f"{r['rest again'][0] / r['bare'][0]:10.2f}")
        print("bare: the tool function with the query embedded (MiniLM on one thread); 'rest again': the same "
              "queries a second time, their embeddings cached by the server")
        if args.cli_queries:
            cli = bench_cli(Path(tmp) / f"run{sizes[0]}", qs[:args.cli_queries])
            best = rows[sizes[0]]["rest"][0]
            print(f"one `daaam search` process per query ({sizes[0]} objects, {args.cli_queries} queries): "
                  f"median {cli[0]:.0f} ms, {cli[0] / best:.0f}× the served query")


if __name__ == "__main__":
    main()
