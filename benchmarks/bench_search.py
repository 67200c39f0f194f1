"""``semantic_search`` latency on scene graphs of 1k / 10k / 100k objects.

Objects get random unit features of dimension 384 (all-MiniLM-L6-v2's), spread over a
60 s recording. The query vector is random, or with ``--real-query`` the MiniLM embedding
of "a red ceramic mug" (the model load is not timed; the embedding is computed once, so
only the search is measured). Per graph size, the median milliseconds per query of:

- ``reused``: :func:`semantic_search` with one :class:`FeatureIndex` built beforehand (how
  the agent and ``daaam eval`` use it);
- ``reused @t``: the same with a temporal filter (``at_s`` = half the recording: a mask, no
  rebuild);
- ``rebuild``: :func:`semantic_search` without an index, i.e. the index rebuilt per query
  (how a one-shot ``daaam search`` pays it);

and ``rebuild / reused`` as a ratio. Usage: ``python benchmarks/bench_search.py [--real-query]
[--sizes 1000,10000,100000]``; about 20 s on one core.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DIM = 384
DURATION_S = 60.0


def make_graph(n: int, rng):  # -> SceneGraph
    import numpy as np

    from daaam_cli.core.scene_graph import ObjectNode, SceneGraph

    feats = rng.standard_normal((n, DIM)).astype(np.float32)
    feats /= np.linalg.norm(feats, axis=1, keepdims=True)
    pos = rng.uniform(-50, 50, (n, 3))
    first = rng.uniform(0, DURATION_S, n)
    objects = [ObjectNode(i, f"object {i}", pos[i], pos[i] - 0.1, pos[i] + 0.1, float(first[i]),
                          float(min(first[i] + 5.0, DURATION_S)), [(float(first[i]), float(min(first[i] + 5, DURATION_S)))],
                          feature=feats[i]) for i in range(n)]
    return SceneGraph(objects=objects)


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> int:
    import numpy as np

    from daaam_cli.query.tools import FeatureIndex, semantic_search

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--real-query", action="store_true", help="Embed the query with MiniLM (load not timed).")
    parser.add_argument("--sizes", default="1000,10000,100000")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    if args.real_query:
        from daaam_cli.models.embedder import make_text_embedder

        t0 = time.perf_counter()
        model = make_text_embedder()
        query_vec = model.embed(["a red ceramic mug"])[0]
        print(f"query: MiniLM embedding of 'a red ceramic mug' (model load {time.perf_counter() - t0:.1f} s, not timed)")
    else:
        query_vec = rng.standard_normal(DIM).astype(np.float32)
        print("query: random unit vector")

    def embed(_texts):
        return query_vec[None, :]

    print(f"numpy {np.__version__}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
          f"{os.cpu_count()} CPUs; median ms per query, top_k = 10")
    header = f"{'objects':>8} {'build index':>12} {'reused':>9} {'reused @t':>10} {'rebuild':>9} {'rebuild/reused':>15}"
    print(header)
    print("-" * len(header))
    for n in (int(s) for s in args.sizes.split(",")):
        graph = make_graph(n, rng)
        t0 = time.perf_counter()
        index = FeatureIndex(graph.objects)
        build_ms = (time.perf_counter() - t0) * 1e3
        reps = 200 if n <= 10_000 else 40
        reused = median_ms(lambda g=graph, ix=index: semantic_search(g, "q", embed, top_k=10, index=ix), reps)
        at = median_ms(lambda g=graph, ix=index: semantic_search(g, "q", embed, top_k=10, at_s=DURATION_S / 2,
                                                                 index=ix), reps)
        rebuild = median_ms(lambda g=graph: semantic_search(g, "q", embed, top_k=10), max(5, reps // 10))
        # correctness: the reused index gives the brute-force top 10
        mat = np.stack([o.feature for o in graph.objects])
        expect = np.argsort(-(mat @ (query_vec / np.linalg.norm(query_vec))), kind="stable")[:10]
        got = [h["id"] for h in semantic_search(graph, "q", embed, top_k=10, index=index)]
        assert got == [graph.objects[i].id for i in expect], "top-10 differs from brute force"
        print(f"{n:>8} {build_ms:>10.1f}ms {reused:>7.3f}ms {at:>8.3f}ms {rebuild:>7.2f}ms {rebuild / reused:>14.0f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
