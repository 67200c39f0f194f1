"""What is gone: a place seen empty gives the placement's absent_since_s, `--at` before and after
it, and the long-term memory metrics (nodes per object, timelines, events) worked out by hand."""

from __future__ import annotations

import json

import numpy as np

from daaam_cli.core.classes import ClassVoteParams
from daaam_cli.core.scene_graph import ObjectNode, Placement, SceneGraph
from daaam_cli.evaluate.longterm import load_events, longterm_metrics, present_at
from daaam_cli.evaluate.memory import GroundTruthObject
from daaam_cli.mapping.views import DepthView, first_seen_empty, last_seen_empty_before
from daaam_cli.optimize.reconcile import ReconcileParams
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


def test_a_place_seen_through_before_the_first_look_was_empty_until_then():
    """The mug put down at 5 s and first observed at 7 s: its place was last seen empty at 4.9 s, so
    a sighting up to then was of something else; a mug there all along was never seen empty."""
    rng = np.random.default_rng(0)
    mug = rng.uniform([-0.1, -0.1, 1.95], [0.1, 0.1, 2.0], (40, 3))
    views = [_view(k, 3.0) for k in range(0, 50)] + [_view(k, 2.0) for k in range(50, 80)]
    first_at_7s = np.array([7 * 10**9])
    test = {"min_share": 0.7, "min_votes": 10, "every_s": 0.0}
    assert last_seen_empty_before(views, [mug], first_at_7s, **test) == [49 * 10**8]
    # a view within a second of the first look does not count
    assert last_seen_empty_before(views, [mug], np.array([55 * 10**8]), **test) == [44 * 10**8]
    # views tested at most every 0.4 s (from the last one back): 7.9, 7.5, ... 5.1, 4.7 s
    assert last_seen_empty_before(views, [mug], first_at_7s, **{**test, "every_s": 0.4}) == [47 * 10**8]
    assert last_seen_empty_before([_view(k, 2.0) for k in range(0, 80)], [mug], first_at_7s, **test) == [None]
    assert last_seen_empty_before(views, [mug], np.array([10**9]), **test) == [None]  # no view a second before


def test_a_sighting_before_its_place_was_seen_empty_or_on_a_leak_is_not_the_objects():
    from daaam_cli.mapping.sightings import Sighting, SightingsConfig, assign_sightings

    rng = np.random.default_rng(1)
    book = rng.uniform([0.0, 0.0, 1.18], [0.2, 0.15, 1.22], (200, 3))
    rgb = np.tile([245, 130, 20], (200, 1))
    chroma = np.array([245, 130, 20]) / 395
    at = [Sighting(k, k * 10**9, np.array([0.1, 0.07, 1.2]), chroma, 0.1, 2.0) for k in (10, 20, 30)]
    cfg = SightingsConfig()
    assert assign_sightings(at, [book], [rgb], [None], cfg)[0].tolist() == [10 * 10**9, 20 * 10**9, 30 * 10**9]
    assert assign_sightings(at, [book], [rgb], [None], cfg, [20 * 10**9])[0].tolist() == [30 * 10**9]
    # the book's fragment holds some of the shelf under it: a sighting of the shelf's edge is not the book's
    shelf = rng.uniform([0.0, 0.0, 1.10], [0.2, 0.02, 1.12], (60, 3))
    pts, colours = np.concatenate([book, shelf]), np.concatenate([rgb, np.tile([235, 205, 30], (60, 1))])
    edge = Sighting(5, 5 * 10**9, np.array([0.1, 0.01, 1.11]), np.array([235, 205, 30]) / 470, 0.1, 2.0)
    assert assign_sightings([edge, at[0]], [pts], [colours], [None], cfg)[0].tolist() == [10 * 10**9]
    assert assign_sightings([edge], [pts], [colours], [None], SightingsConfig(own_colour_max_diff=0.0))[0].tolist() \
        == [5 * 10**9]


def test_a_flat_book_taken_off_a_cabinet_is_seen_empty_within_the_absence_margin():
    # A book 3 cm thick lying on a cabinet top: once it is taken away the camera sees the top
    # 7 cm beyond the book's points along its rays (an oblique view). That is within the motion
    # check's 10 cm margin but beyond map.lift.absence_through_margin_m (5 cm by default).
    from daaam_cli.mapping.config import LiftConfig

    rng = np.random.default_rng(1)
    book = rng.uniform([-0.1, -0.1, 1.96], [0.1, 0.1, 1.97], (40, 3))
    views = [_view(k, 1.965) for k in range(0, 50)] + [_view(k, 2.035) for k in range(50, 80)]
    seen = np.array([2 * 10**9])
    margin = LiftConfig().absence_through_margin_m
    assert margin == 0.05
    assert first_seen_empty(views, [book], seen, min_share=0.7, min_votes=10, every_s=0.0, through_margin_m=margin,
                            consistent_margin_m=margin) == [5 * 10**9]
    assert first_seen_empty(views, [book], seen, min_share=0.7, min_votes=10, every_s=0.0, through_margin_m=0.1,
                            consistent_margin_m=0.05) == [None]
    # the book still there, its returns 2 cm off either way (depth noise): never empty
    noisy = [DepthView(k * 10**8, np.eye(4), K, (160, 120),
                       (1.965 + rng.uniform(-0.02, 0.02, (15, 20))).astype(np.float32), 8) for k in range(80)]
    assert first_seen_empty(noisy, [book], seen, min_share=0.7, min_votes=10, every_s=0.0, through_margin_m=margin,
                            consistent_margin_m=margin) == [None]


def test_a_flat_object_taken_away_is_seen_empty_by_the_colour_of_its_place():
    # A purple book lying on a blue cabinet, 2 m in front of the camera: taken away at 5 s, the depth
    # there hardly changes (the cabinet's top lies 3 cm behind), but the colour does. Seen empty at the
    # first of two views in a row whose colour changed; not when it stays purple, when one view alone
    # changed (someone passing), when something nearer hides it, or with the colour test off.
    rng = np.random.default_rng(1)
    book = np.c_[rng.uniform(-0.3, 0.3, (400, 2)), np.full(400, 2.0)]
    purple, blue = np.array([130, 50, 180], np.uint8), np.array([40, 60, 200], np.uint8)
    book_rgb = np.tile(purple, (400, 1))

    def view(tenth, colour, depth=2.03):
        v = _view(tenth, depth)
        v.rgb_small, v.rgb_scale = np.tile(colour, (30, 40, 1)), 4
        return v

    seen_at_2s = np.array([2 * 10**9])
    kw = dict(min_share=0.7, min_votes=10, every_s=0.0, colour_points=[(book, book_rgb)], colour_change=0.06)
    gone = [view(k, purple) for k in range(20, 50)] + [view(k, blue) for k in range(50, 80)]
    assert first_seen_empty(gone, [book], seen_at_2s, **kw) == [5 * 10**9]
    assert first_seen_empty(gone, [book], seen_at_2s, **{**kw, "colour_change": 0.0}) == [None]
    still = [view(k, purple) for k in range(20, 80)]
    assert first_seen_empty(still, [book], seen_at_2s, **kw) == [None]
    passing = [view(k, blue if k == 50 else purple) for k in range(20, 80)]
    assert first_seen_empty(passing, [book], seen_at_2s, **kw) == [None]
    hidden = [view(k, blue, depth=1.0) for k in range(20, 80)]
    assert first_seen_empty(hidden, [book], seen_at_2s, **kw) == [None]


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
    # each node for its nearest object only: the mug's node is not the table's duplicate
    assert (by_id[1]["nodes_assigned"], by_id[3]["nodes_assigned"], by_id[4]["nodes_assigned"]) == (1, 2, 1)
    assert m["duplicated_share_assigned"] == 1 / 3 and abs(m["nodes_per_found_object_assigned"] - 4 / 3) < 1e-9
    # a perfect memory (the ground truth as the graph) under the first count: the mug is within the table's reach
    assert m["ground_truth_duplicated_share"] == 1 / 3 and abs(m["ground_truth_nodes_per_found_object"] - 4 / 3) < 1e-9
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
    assert m["event_rows"][0]["known_assigned"] is None and m["event_rows"][0]["knowable"] is True
    # a bottle beside the mug stays: under the count its node is "present" at the mug's place, so not
    # even a perfect memory knows the removal; counting only the mug's own nodes, it is known
    bottle = _gt(5, "bottle", [1.2, 0.0, 0.8], [(1.0, 20.0)], size=0.2)
    graph.objects.append(_object(16, [1.2, 0.0, 0.8], 1.0, 20.0, side=0.2))
    m = longterm_metrics(graph, [mug, box, plant, table, bottle], events[:1], 20.0)
    row = m["event_rows"][0]
    assert row["present_at_old_place"] == [16] and row["known"] is False
    assert row["known_assigned"] is True and row["knowable"] is False
    assert (m["events_known"], m["events_known_assigned"], m["events_known_by_ground_truth"]) == (0, 1, 0)
    gt_file = tmp_path / "gt.json"
    gt_file.write_text(json.dumps({"duration_s": 20.0, "events": events + [{"type": "walk", "start_s": 1.0}]}))
    assert load_events(gt_file) == (events, 20.0)


def _surface_fragment(fid, points, frames, feature, rgb=(200, 40, 40), classes=None):
    from daaam_cli.optimize.reconcile import FragmentRecord

    pts = np.asarray(points, float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return FragmentRecord(fid, (lo + hi) / 2, lo, hi, np.asarray(frames), np.asarray(feature, float),
                          descriptions=[(f"look {fid}", float(frames[0]), float(frames[-1]))],
                          timeline=[(float(frames[0]), float(frames[-1]))], first_seen_s=float(frames[0]),
                          last_seen_s=float(frames[-1]), num_observations=len(frames),
                          points_xyz=pts, points_rgb=np.tile(np.asarray(rgb, np.uint8), (len(pts), 1)),
                          class_weights=dict(classes or {}))


def _box_surface(centre, size=(0.3, 0.2, 0.25), step=0.02, faces=("front", "top", "side")):
    """Points on some faces of a box: a partial view of it."""
    c, s = np.asarray(centre, float), np.asarray(size, float)
    u = np.arange(-0.5, 0.5 + 1e-9, step / s.min())
    g = np.array(np.meshgrid(u, u)).reshape(2, -1).T
    out = []
    if "front" in faces:
        out.append(np.c_[g[:, 0] * s[0], np.full(len(g), -s[1] / 2), g[:, 1] * s[2]])
    if "back" in faces:
        out.append(np.c_[g[:, 0] * s[0], np.full(len(g), s[1] / 2), g[:, 1] * s[2]])
    if "top" in faces:
        out.append(np.c_[g[:, 0] * s[0], g[:, 1] * s[1], np.full(len(g), s[2] / 2)])
    if "side" in faces:
        out.append(np.c_[np.full(len(g), s[0] / 2), g[:, 0] * s[1], g[:, 1] * s[2]])
    return np.unique(np.round(np.concatenate(out) / 0.02) * 0.02, axis=0) + c


def test_a_revisit_after_a_long_gap_joins_the_old_node_and_look_alikes_stay_two():
    from daaam_cli.optimize.reconcile import reconcile

    first = _surface_fragment(0, _box_surface([1, 0, 0.9]), [10, 11, 12], [1.0, 0.0, 0.0])
    # 20 minutes later, from another side, with a description that does not agree (cosine 0.1)
    again = _surface_fragment(1, _box_surface([1.005, 0, 0.9], faces=("top", "side", "back")), [12000, 12001],
                              [0.1, 0.995, 0.0])
    merged = reconcile([first, again])
    assert len(merged) == 1 and merged[0].timeline == [(10.0, 12.0), (12000.0, 12001.0)]
    # a look-alike beside it (same colour, same shape, 35 cm away) shares no points: two objects
    twin = _surface_fragment(2, _box_surface([1.35, 0, 0.9]), [12000, 12001], [1.0, 0.0, 0.0])
    assert len(reconcile([first, twin])) == 2
    # another colour at the same place (something else put there) stays apart
    other = _surface_fragment(3, _box_surface([1.0, 0, 0.9], faces=("top", "side", "back")), [12000, 12001],
                              [0.1, 0.995, 0.0], rgb=(40, 40, 200))
    assert len(reconcile([first, other])) == 2
    # two tracks of one surface in the same frames (co-visible duplicates) join
    dup = _surface_fragment(4, _box_surface([1.0, 0.005, 0.9], faces=("front", "top")), [10, 11, 12],
                            [0.2, 0.98, 0.0])
    assert len(reconcile([first, dup])) == 1
    # a magazine lying on a table top: it lies on the table's surface but covers a sliver of it
    top = np.c_[np.array(np.meshgrid(np.arange(0, 1.2, 0.02), np.arange(0, 0.8, 0.02))).reshape(2, -1).T,
                np.full(60 * 40, 0.75)]
    table = _surface_fragment(5, top, [10, 11, 12], [0.0, 0.0, 1.0], rgb=(200, 60, 50))
    magazine = _surface_fragment(6, top[(top[:, 0] < 0.3) & (top[:, 1] < 0.2)] + [0, 0, 0.01], [10, 11],
                                 [0.0, 0.0, 1.0], rgb=(200, 60, 50))
    assert len(reconcile([table, magazine], ReconcileParams(part_min_attached_fraction=0))) == 2
    # confident different classes never join
    cup = _surface_fragment(7, _box_surface([1.0, 0, 0.9]), [12000], [1.0, 0.0, 0.0], classes={"cup": 3.0})
    bowl = _surface_fragment(8, _box_surface([1.0, 0, 0.9]), [10], [1.0, 0.0, 0.0], classes={"bowl": 3.0})
    assert len(reconcile([cup, bowl], class_params=ClassVoteParams())) == 2
    # the merge can be switched off
    assert len(reconcile([first, again], ReconcileParams(twin_min_overlap=0))) == 2
