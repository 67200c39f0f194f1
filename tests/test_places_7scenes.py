"""Places around the table of the real 7-Scenes redkitchen (issue 4: "places cover the floor
around the table").

The whole 1000-frame sequence is ingested and mapped at every 2nd frame with the default
configuration (the folder is recognised as a hand-held recording, so the person's footprint is
used). The table with its chairs was located once by hand from the mapped surface (the
connected region of surface 0.55-0.85 m above the floor in the middle of the kitchen, 3.0 m ×
1.7 m): its corners at table height in the 7-Scenes world frame are ``TABLE_CORNERS``. One long
side faces the counters (a 0.5-0.6 m gap, partly never seen), the other the open floor where the
camera was carried; one short end faces the back counter and the other the counter wall.
"""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
from conftest import shared_data

from daaam_cli.artifacts import layout
from daaam_cli.artifacts import map_tables as mt
from daaam_cli.artifacts.parquet_io import read_table

TABLE_CORNERS = np.array([[-1.423, 0.330, 1.041], [1.576, 0.353, 1.100],
                          [1.552, -0.414, 2.617], [-1.447, -0.437, 2.558]])


def side_of_table(p_xyz: np.ndarray) -> tuple[str, np.ndarray]:
    """Which side of the table box a point lies beyond (the box's own axes u, v), and its
    box coordinates (0..1 inside)."""
    u = TABLE_CORNERS[1] - TABLE_CORNERS[0]
    v = TABLE_CORNERS[3] - TABLE_CORNERS[0]
    st, *_ = np.linalg.lstsq(np.stack([u, v], 1), p_xyz - TABLE_CORNERS[0], rcond=None)
    d = (st - 0.5) / 0.5
    if abs(d[0]) >= abs(d[1]):
        return ("-u" if d[0] < 0 else "+u"), st
    return ("-v" if d[1] < 0 else "+v"), st


@pytest.fixture(scope="module")
def kitchen_run(tmp_path_factory):
    from daaam_cli.cli.main import main

    src = shared_data("7scenes_redkitchen_tsdf")
    run = tmp_path_factory.mktemp("kitchen") / "RUN"
    assert main(["ingest", str(src), "--out", str(run)]) == 0
    assert main(["map", str(run), "--set", "map.frame_stride=2"]) == 0
    return run


def test_places_cover_three_sides_of_the_table(kitchen_run):
    run = kitchen_run
    summary = json.loads((run / layout.MAP_SUMMARY).read_text())
    assert summary["platform"] == "handheld" and summary["footprint_radius_m"] == pytest.approx(0.1)
    places = read_table(run / layout.MAP_PLACES, mt.PLACES_FORMAT, mt.MAJOR)
    centres = np.asarray(places.column("centre_xyz").to_pylist())
    sides = {}
    for pid, c in zip(places.column("place_id").to_pylist(), centres, strict=True):
        side, st = side_of_table(c)
        sides.setdefault(side, []).append(pid)
        # near the table: within 1.5 m of its box, measured in box units of its 3.0 x 1.7 m sides
        assert -0.6 < st[0] < 1.6 and -1.0 < st[1] < 2.0, (pid, st)
    # the open side where the camera was carried, the back and the counter side
    assert {"-v", "-u", "+v"} <= set(sides), sides
    assert len(sides["-v"]) >= 2
    edges = read_table(run / layout.MAP_PLACE_EDGES, mt.EDGES_FORMAT, mt.MAJOR).to_pydict()
    assert set(edges["via"]) <= {"side", "corridor"} and "corridor" in edges["via"]
    g = nx.Graph()
    g.add_nodes_from(places.column("place_id").to_pylist())
    g.add_edges_from(zip(edges["place_a"], edges["place_b"], strict=True))
    # the back strip is reached through a passage too narrow for a rectangle: a corridor edge
    # joins it to the walked side, so the open side and the back are one component
    back, open_side = sides["-u"], sides["-v"]
    assert any(nx.has_path(g, a, b) for a in back for b in open_side)
    for a, b, via, length in zip(edges["place_a"], edges["place_b"], edges["via"], edges["length_m"], strict=True):
        straight = np.linalg.norm(centres[a] - centres[b])
        assert length >= straight - 0.15, (a, b, via)  # walking is never shorter than the straight line


def test_traversability_picture_and_arrays(kitchen_run):
    import cv2

    img = cv2.imread(str(kitchen_run / layout.MAP_TRAVERSABILITY_PNG))
    grid = np.load(kitchen_run / layout.MAP_TRAVERSABILITY_NPZ)
    assert img.shape[:2] == tuple(8 * n for n in grid["label"].shape)
    assert grid["traversable"].sum() == json.loads((kitchen_run / layout.MAP_SUMMARY).read_text())["traversable_cells"]
    assert abs(float(grid["up_world"] @ grid["axis_a_world"])) < 1e-9
    # green (traversable) pixels cover the traversable cells
    green = (img[:, :, 0] == 0) & (img[:, :, 1] == 200) & (img[:, :, 2] == 0)
    assert green.sum() > 0.5 * 64 * (grid["traversable"] & ~grid["floor_from_trajectory"]
                                     & ~grid["floor_from_free_space"]).sum()
