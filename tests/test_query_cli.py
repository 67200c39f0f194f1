"""The five agent tools as CLI commands, on a small graph with real MiniLM features."""

from __future__ import annotations

import json

import numpy as np
import pytest
from memory_graph import build_graph, save_run


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return save_run(build_graph(), tmp_path_factory.mktemp("qrun") / "run")


def _json(daaam, *args):
    rc, out, err = daaam(*args, "--json")
    assert rc == 0, err
    return json.loads(out)


def test_search_ranks_by_description_and_prints_graph_fields(daaam, run):
    hits = _json(daaam, "search", run, "red mug", "--top-k", "3")
    assert [h["id"] for h in hits][:2] in ([1, 6], [6, 1])
    assert len(hits) == 3
    assert hits[0]["score"] >= hits[1]["score"] >= hits[2]["score"]
    top = next(h for h in hits if h["id"] == 1)
    for key in ("description", "position_xyz", "observation_timeline", "history", "placements", "first_seen_s",
                "last_seen_s", "region_id", "bbox_min_xyz"):
        assert key in top
    assert top["observation_timeline"] == [[2.5, 5.0], [15.0, 19.0]]
    assert "feature" not in top
    chair = _json(daaam, "search", run, "somewhere to sit", "--top-k", "1")
    assert chair[0]["id"] == 2
    rc, out, err = daaam("search", run, "red mug", "--top-k", "2")
    assert rc == 0 and "ceramic" in out and "2 results" in out


def test_search_at_sees_only_what_was_observed(daaam, run):
    hits = _json(daaam, "search", run, "red mug", "--at", "5")
    assert {h["id"] for h in hits} == {1, 3, 5}  # chair (8 s), person (12 s), second mug (16 s) not yet seen
    mug = next(h for h in hits if h["id"] == 1)
    assert mug["observation_timeline"] == [[2.5, 5.0]]
    assert mug["position_xyz"] == [1.0, 0.0, 0.9]  # where it stood at 5 s, before it was moved
    assert mug["description"] == "a mug"
    # a scene_graph.json path works as RUN
    same = _json(daaam, "search", run / "cluster" / "scene_graph.json", "red mug", "--at", "5")
    assert [h["id"] for h in same] == [h["id"] for h in hits]
    rc, _, err = daaam("search", run, "mug", "--at", "-1")
    assert rc == 2 and "--at" in err


def test_fragments_in_radius(daaam, run):
    near = _json(daaam, "fragments-in-radius", run, "--position", "2", "2", "0.5", "--radius", "1")
    assert [h["id"] for h in near] == [2]
    assert near[0]["distance_m"] == pytest.approx(0.304, abs=1e-3)
    wide = _json(daaam, "fragments-in-radius", run, "--position", "1", "0", "0.5", "--radius", "3")
    dists = [h["distance_m"] for h in wide]
    assert dists == sorted(dists) and {1, 3, 5} <= {h["id"] for h in wide}
    assert 2 not in {h["id"] for h in _json(daaam, "fragments-in-radius", run, "--position", "2", "2", "0.5",
                                                "--at", "7")}
    rc, out, _ = daaam("fragments-in-radius", run, "--position", "2", "2", "0.5")
    assert rc == 0 and "office" in out and "blue" in out
    rc, _, err = daaam("fragments-in-radius", run, "--position", "2", "2", "0.5", "--radius", "0")
    assert rc == 2 and "radius" in err


def test_regions(daaam, run):
    info = _json(daaam, "regions", run)
    assert [r["name"] for r in info] == ["kitchen", "office"]
    assert info[0]["time_spent_s"] == 12.0 and info[0]["num_objects"] == 3
    early = _json(daaam, "regions", run, "--at", "5")
    assert [r["name"] for r in early] == ["kitchen"]
    assert early[0]["visits"] == [{"enter_s": 0.0, "exit_s": 5.0, "entry_xyz": [0.0, 0.0, 0.0],
                                   "exit_xyz": [1.0, 1.0, 0.0]}]
    rc, out, _ = daaam("regions", run)
    assert rc == 0 and "kitchen" in out and "office" in out


def test_objects_in_region(daaam, run):
    hits = _json(daaam, "objects-in-region", run, "1", "a chair")
    assert [h["id"] for h in hits] == [2, 6]
    assert [h["id"] for h in _json(daaam, "objects-in-region", run, "0", "mug", "--top-k", "1")] == [1]
    rc, out, _ = daaam("objects-in-region", run, "1", "a chair")
    assert rc == 0 and "office" in out and "blue" in out
    rc, _, err = daaam("objects-in-region", run, "7", "a chair")
    assert rc == 2 and "region 7 does not exist" in err and len(err.strip().splitlines()) == 1
    rc, _, err = daaam("objects-in-region", run, "1", "a chair", "--at", "5")
    assert rc == 2 and "known regions: 0" in err


def test_trajectory(daaam, run):
    poses = _json(daaam, "trajectory", run, "--start", "0", "--end", "20", "--num", "5")
    assert [p["t_s"] for p in poses] == [0.0, 5.0, 10.0, 15.0, 20.0]
    assert poses[1]["position_xyz"] == [0.5, 0.25, 0.0] and poses[1]["heading_deg"] == 45.0
    assert _json(daaam, "trajectory", run, "--start", "0", "--end", "20", "--at", "10")[-1]["t_s"] == 10.0
    assert len(_json(daaam, "trajectory", run, "--start", "0", "--end", "20")) == 10
    rc, out, _ = daaam("trajectory", run, "--start", "0", "--end", "4", "--num", "3")
    assert rc == 0 and "heading" in out


def test_query_embedding_must_match_the_graph_text_model(daaam, tmp_path):
    def onehot(texts):
        return np.eye(8)[[i % 8 for i in range(len(texts))]]

    other = save_run(build_graph(embed=onehot, feature_models={"text": "test-onehot"}), tmp_path / "other")
    rc, _, err = daaam("search", other, "red mug")
    assert rc == 2
    assert "made with 'test-onehot'" in err and "minilm" in err and len(err.strip().splitlines()) == 1
    # tools that need no embedding still work on such a graph
    rc, _, _ = daaam("regions", other)
    assert rc == 0
    wrong_dim = save_run(build_graph(embed=onehot, feature_models={"text_backend": "minilm", "text_model": "x",
                                                                   "text_dim": 8}), tmp_path / "dim")
    rc, _, err = daaam("search", wrong_dim, "red mug")
    assert rc == 2 and "8-d" in err


def test_missing_scene_graph_is_one_line(daaam, tmp_path):
    rc, _, err = daaam("search", tmp_path / "nothing", "mug")
    assert rc == 2 and "no scene graph" in err and len(err.strip().splitlines()) == 1
