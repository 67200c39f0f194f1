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


# -- labels and the picture's label placement ---------------------------------------------------

@pytest.mark.parametrize("description, label", [
    ("a light blue and gray object about 1.3 m tall and 2.6 m wide, standing on the floor",
     "light blue and gray object"),
    ("a gray chair 0.45 m above the floor, 0.38 m tall", "gray chair"),
    ("a white and beige object about 0.21 m tall and 0.41 m wide, 0.27 m above the floor", "white and beige object"),
    ("a brown object about 8 cm tall on another object", "brown object"),
    ("The white ceramic coffee mug with a handle, next to the kettle.", "white ceramic coffee mug"),
    ("an extremely large pale gray and white office swivel chair", "and white office swivel chair"[4:]),
    ("a mug", "mug"),
])
def test_noun_phrase_is_the_opening_phrase_never_cut_inside(description, label):
    from daaam_cli.export.labels import noun_phrase

    assert noun_phrase(description) == label


def test_short_label_prefers_the_class():
    from daaam_cli.export.labels import short_label

    mug, chair, _ = _graph().objects
    mug.class_name = "cup"
    assert short_label(mug) == "cup" and short_label(chair) == "blue chair"


def _crowded_counter() -> SceneGraph:
    """60 objects along a 3 m counter, 5 cm apart, with 7-Scenes-like descriptions."""
    import numpy as np

    from daaam_cli.core.scene_graph import ObjectNode

    colours = ["gray", "white and beige", "brown and gray thin", "light blue and gray", "red tall"]
    objects = []
    for k in range(60):
        xyz = np.array([0.05 * k, 0.02 * (k % 3), 0.9])
        desc = f"a {colours[k % 5]} object about 0.2 m tall and 0.1 m wide, on another object, 0.9 m above the floor"
        objects.append(ObjectNode(k, desc, xyz, xyz - 0.05, xyz + 0.05, 0.0, 1.0, [(0.0, 1.0)],
                                  num_observations=100 - k, class_name="cup" if k % 7 == 0 else None))
    return SceneGraph(objects)


def test_png_labels_never_overlap_and_are_whole_phrases(tmp_path):
    from itertools import combinations

    from daaam_cli.export.png import write_png

    graph = _crowded_counter()
    drawn = write_png(graph, tmp_path / "g.png", max_labels=40)
    labels = drawn["labels"]
    assert 8 <= len(labels) < 40 and drawn["skipped"] == 40 - len(labels)  # a crowd: some left out
    for a, b in combinations(labels, 2):
        assert not (a.box_px[0] < b.box_px[2] and b.box_px[0] < a.box_px[2] and a.box_px[1] < b.box_px[3]
                    and b.box_px[1] < a.box_px[3]), (a.text, b.text)
    assert any(label.leader for label in labels)  # pushed away from its marker: a leader line
    phrases = {"cup", "gray object", "white and beige object", "brown and gray thin object",
               "light blue and gray object", "red tall object"}
    assert {label.text for label in labels} <= phrases
    # the most observed objects come first
    assert labels[0].text == "cup"


def test_dynamic_objects_move_along_their_trajectory_in_rrd_and_mcap(tmp_path):
    """The person of the test graph walks from y=2 to y=4 between 12 s and 14 s."""
    import numpy as np

    pytest.importorskip("rerun", reason="rerun-sdk is a test dependency")
    pytest.importorskip("foxglove", reason="foxglove-sdk is a test dependency")
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    from rerun.chunk import RrdReader

    from daaam_cli.export.foxglove_mcap import write_mcap
    from daaam_cli.export.rerun_rrd import write_rrd
    from daaam_cli.export.scene import graph_scene

    view = graph_scene(_graph())
    write_rrd(view, tmp_path / "g.rrd")
    centers, times = [], []
    for chunk in RrdReader(tmp_path / "g.rrd").stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/world/objects/3" and "Boxes3D:centers" in batch.schema.names:
            centers += [c[0] for c in batch.column("Boxes3D:centers").to_pylist()]
            times += [t.total_seconds() for t in batch.column("time").to_pandas()]
    order = np.argsort(times)
    # the box keeps its offset from the object's position: box centre (0.5, 0.5, 0.5) − position (0, 3, 0.9)
    assert np.allclose(np.asarray(centers)[order], [[0.5, -0.5, 0.5], [0.5, 1.5, 0.5]], atol=1e-6)
    assert np.allclose(np.asarray(times)[order], [12.0, 14.0])
    write_mcap(view, tmp_path / "g.mcap")
    seen = []
    with open(tmp_path / "g.mcap", "rb") as f:
        for _, channel, message, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if channel.topic == "/daaam/objects":
                seen += [(message.log_time, e.cubes[0].pose.position.y) for e in msg.entities if e.id == "object/3"]
    assert [(t - 123) / 1e9 for t, _ in seen] == pytest.approx([12.0, 14.0]) and [y for _, y in seen] == \
        pytest.approx([-0.5, 1.5])
