"""Exporters round-trip: JSON, GraphML (networkx and igraph), Spark-DSG, PNG."""

from __future__ import annotations

import json

import networkx as nx
import pytest
from test_scene_graph import _graph

from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.export import formats


def test_json_round_trip(tmp_path):
    g = _graph()
    formats.write_json(g, tmp_path / "g.json")
    back = SceneGraph.from_dict(json.loads((tmp_path / "g.json").read_text()))
    assert back.to_dict() == g.to_dict()


def test_graphml_opens_in_networkx_and_igraph(tmp_path):
    igraph = pytest.importorskip("igraph", reason="python-igraph is a test dependency")
    g = _graph()
    path = tmp_path / "g.graphml"
    formats.write_graphml(g, path)
    nxg = nx.read_graphml(path)
    ig = igraph.Graph.Read_GraphML(str(path))
    expected_nodes = len(g.objects) + len(g.places) + len(g.regions) + len(g.agent)
    assert nxg.number_of_nodes() == ig.vcount() == expected_nodes
    assert nxg.number_of_edges() == ig.ecount()
    assert set(ig.vs["id"]) == set(nxg.nodes)
    mug = nxg.nodes["object:1"]
    assert mug["description"] == "a red mug"
    assert json.loads(mug["observation_timeline"]) == [[2.0, 5.0], [15.0, 20.0]]


def test_spark_dsg_loads_back(tmp_path):
    dsg = pytest.importorskip("spark_dsg")
    g = _graph()
    path = tmp_path / "g.sparkdsg.json"
    formats.write_spark_dsg(g, path)
    loaded = dsg.DynamicSceneGraph.load(str(path))
    assert loaded.num_nodes() == len(g.objects) + len(g.places) + len(g.regions) + len(g.agent)
    node = loaded.get_node(dsg.NodeSymbol("O", 1))
    assert node.attributes.metadata.get()["description"] == "a red mug"
    assert loaded.has_edge(dsg.NodeSymbol("t", 0), dsg.NodeSymbol("t", 1))
    assert "TRAVERSABILITY" in loaded.layer_names


def test_png(tmp_path):
    import numpy as np

    path = tmp_path / "g.png"
    formats.write_png(_graph(), path, background_xyz=np.random.default_rng(0).uniform(-1, 4, (500, 3)))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
