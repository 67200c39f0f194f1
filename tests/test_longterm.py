"""What is gone: a place seen empty gives the placement's absent_since_s, `--at` before and after
it, and the long-term memory metrics (nodes per object, timelines, events) worked out by hand."""

from __future__ import annotations

import json

import numpy as np

from daaam_cli.core.scene_graph import ObjectNode, Placement, SceneGraph
from daaam_cli.evaluate.longterm import load_events, longterm_metrics, present_at
from daaam_cli.evaluate.memory import GroundTruthObject
from daaam_cli.mapping.views import DepthView, first_seen_empty
from daaam_cli.query.tools import object_record

K = np.array([[100.0, 0, 80], [0, 100.0, 60], [0, 0, 1]])


def _view(tenth: int, depth_m: float) -> DepthView:
    """A camera at the origin looking along +z at ``tenth`` × 0.1 s, every block returning
    ``depth_m`` (0: none)."""
    return DepthView(tenth * 10**8, np.eye(4), K, (160, 120), np.full((15, 20), depth_m, np.float32), 8)


def test_a_place_seen_through_after_the_last_look_is_seen_empty_then():
    rng = np.random.default_rng(0)
    mug = rng.uniform([-0.1, -0.1, 1.95], [0.1, 0.1, 2.0], (40, 3))  # a surface 2 m in front of the camera
    views = ([_view(k, 2.0) for k in range(0, 50)]  # still there (a return at its depth)
             + [_view(k, 3.0) for k in range(50, 80)])  # the wall behind it: taken away at 5 s
    seen_at_2s = np.array([2 * 10**9])
    assert first_seen_empty(views, [mug], seen_at_2s, min_share=0.7, min_votes=10, every_s=0.0) == [5 * 10**9]
    # a view within a second of the last look does not count (it may overlap the observation)
    seen_at_45 = np.array([45 * 10**8])
    assert first_seen_empty(views, [mug], seen_at_45, min_share=0.7, min_votes=10, every_s=0.0) == [56 * 10**8]
    # views are tested at most every `every_s`: the absence is known to that resolution
    assert first_seen_empty(views, [mug], seen_at_2s, min_share=0.7, min_votes=10, every_s=0.3) == [51 * 10**8]
    # never seen through, or no return at all (nothing to tell): never empty
    for depth in (2.0, 0.0):
        still = [_view(k, depth) for k in range(0, 80, 5)]
        assert first_seen_empty(still, [mug], seen_at_2s, min_share=0.7, min_votes=10) == [None]
    # a nearer surface hides the place (someone stands in front): no vote either way
    hidden = [_view(k, 1.0) for k in range(30, 80, 5)]
    assert first_seen_empty(hidden, [mug], seen_at_2s, min_share=0.7, min_votes=10) == [None]
    # a few points seen through at the edge of the view do not make it gone
    assert first_seen_empty(views, [mug[:5]], seen_at_2s, min_share=0.7, min_votes=10, every_s=0.0) == [None]


def _object(i: int, xyz, first: float, last: float, absent: float | None = None, side: float = 0.1) -> ObjectNode:
    xyz = np.asarray(xyz, float)
    return ObjectNode(i, f"object {i}", xyz, xyz - side / 2, xyz + side / 2, first, last, [(first, last)],
                      placements=[Placement(xyz, first, last, absent)])


def test_at_shows_a_removed_object_gone_only_after_its_place_was_seen_empty():
    graph = SceneGraph(objects=[_object(1, [1, 0, 0.8], 2.0, 5.0, absent=12.0), _object(2, [3, 0, 0.8], 1.0, 20.0)])
    before, after = graph.at(10.0), graph.at(15.0)
    assert before.objects[0].placements[0].absent_since_s is None  # not known yet at 10 s
    assert object_record(before.objects[0])["gone_since_s"] is None
    assert after.objects[0].placements[0].absent_since_s == 12.0
    assert object_record(after.objects[0])["gone_since_s"] == 12.0
    assert object_record(after.objects[1])["gone_since_s"] is None
    p = graph.objects[0].placements[0]
    assert p.present_at(4.0) and p.present_at(11.9) and not p.present_at(12.0) and not p.present_at(1.0)
    back = SceneGraph.from_dict(json.loads(json.dumps(graph.to_dict())))  # round trip keeps it
    assert back.objects[0].placements[0].absent_since_s == 12.0 and back.objects[1].placements[0].absent_since_s is None


def test_search_at_says_gone_since(daaam, tmp_path):
    from memory_graph import build_graph, save_run

    graph = build_graph()
    graph.objects[2].placements = [Placement(np.asarray(graph.objects[2].position_xyz), 1.0, 18.0, 19.0)]
    run = save_run(graph, tmp_path / "run")
    rc, out, _ = daaam("search", run, "a green potted plant", "--top-k", "1", "--json")
    assert rc == 0 and json.loads(out)[0]["gone_since_s"] == 19.0
    rc, out, _ = daaam("search", run, "a green potted plant", "--top-k", "1", "--at", "18.5", "--json")
    assert rc == 0 and json.loads(out)[0]["gone_since_s"] is None  # not known yet at 18.5 s
    from daaam_cli.cli.console import out as table_console

    width = table_console.width
    table_console.width = 300  # one line per row
    try:
        rc, out, _ = daaam("search", run, "a green potted plant", "--top-k", "1")
    finally:
        table_console.width = width
    assert rc == 0 and "a green potted plant [gone since 19.0 s]" in out


def _gt(i, cls, xyz, visible, size=0.1, placements=None):
    return GroundTruthObject(i, cls, "red", f"a {cls}", np.asarray(placements or [xyz], float).reshape(-1, 3),
                             np.zeros((0, 4)), tuple(visible), np.full(3, size))


def test_longterm_metrics_by_hand(tmp_path):
    mug = _gt(1, "mug", [1.0, 0.0, 0.8], [(2.0, 5.0)])
    box = _gt(2, "box", [3.0, 0.0, 0.8], [(1.0, 4.0), (18.0, 20.0)], size=0.3,
              placements=[[3.0, 0.0, 0.8], [5.0, 0.0, 0.8]])  # moved at 10 s: not static
    plant = _gt(3, "plant", [0.0, 2.0, 0.3], [(1.0, 20.0)], size=0.8)
    table = _gt(4, "table", [1.0, 0.1, 0.4], [(0.5, 20.0)], size=1.2)
    graph = SceneGraph(objects=[
        _object(10, [1.02, 0.0, 0.8], 2.1, 5.0, absent=13.0),  # the mug, seen gone at 13 s
        _object(11, [3.0, 0.0, 0.8], 1.0, 4.0, side=0.3),  # the box at its first place, never seen gone
        _object(12, [5.0, 0.0, 0.8], 18.0, 20.0, side=0.3),  # ... and at its second
        _object(13, [0.0, 2.1, 0.3], 1.5, 9.0, side=0.8), _object(14, [0.1, 1.9, 0.3], 12.0, 20.0, side=0.8),  # split
        _object(15, [1.0, 0.1, 0.4], 0.5, 20.0, side=1.2),  # the table the mug stood on: not the mug
    ])
    events = [{"type": "removed", "t_s": 10.0, "object_id": 1, "position_xyz": [1.0, 0.0, 0.8]},
              {"type": "moved", "t_s": 10.0, "object_id": 2, "from_xyz": [3.0, 0.0, 0.8], "to_xyz": [5.0, 0.0, 0.8]}]
    m = longterm_metrics(graph, [mug, box, plant, table], events, 20.0)
    # static (the box moved): the mug (1 node within 0.3 m; the table's centre is 0.41 m off), the plant
    # (split: 2 within 0.4 m), the table (its own node and the mug's, 0.41 m off, within its 0.6 m reach)
    assert m["static_objects"] == 3 and m["found"] == 3
    by_id = {r["gt_id"]: r for r in m["objects"]}
    assert (by_id[1]["nodes"], by_id[3]["nodes"], by_id[4]["nodes"]) == (1, 2, 2)
    assert m["duplicated"] == 2 and abs(m["nodes_per_found_object"] - 5 / 3) < 1e-9
    # nearest nodes: mug → 10 (|2.1-2|, |5-5|), plant → 13 (|1.5-1|, |9-20|), table → 15 (0, 0)
    assert by_id[1]["first_seen_error_s"] == 0.1 and by_id[3]["last_seen_error_s"] == 11.0
    rows = {r["type"]: r for r in m["event_rows"]}
    assert rows["removed"]["known"] is True and rows["removed"]["remembered_before"] == [10]
    assert rows["moved"]["known"] is False and rows["moved"]["present_at_old_place"] == [11]
    assert rows["moved"]["present_at_new_place"] == [12]
    assert m["events_known"] == 1 and m["events_never_remembered"] == 0
    # the box's old place seen empty at 15 s: the move is known too
    graph.objects[1].placements[0].absent_since_s = 15.0
    assert longterm_metrics(graph, [mug, box, plant, table], events, 20.0)["events_known"] == 2
    # a removal of something never in memory is neither known nor unknown
    never = [{"type": "removed", "t_s": 10.0, "object_id": 9, "position_xyz": [7.0, 7.0, 0.0]}]
    m = longterm_metrics(graph, [mug, box, plant, table], never, 20.0)
    assert m["event_rows"][0]["known"] is None and m["events_never_remembered"] == 1
    assert not present_at(graph.objects[0], np.array([1.0, 0.0, 0.8]), 14.0, 0.3)
    assert present_at(graph.objects[0], np.array([1.0, 0.0, 0.8]), 12.0, 0.3)
    gt_file = tmp_path / "gt.json"
    gt_file.write_text(json.dumps({"duration_s": 20.0, "events": events + [{"type": "walk", "start_s": 1.0}]}))
    assert load_events(gt_file) == (events, 20.0)
