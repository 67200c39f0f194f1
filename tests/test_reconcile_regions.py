"""Reconciliation and region clustering on small constructed cases with known answers."""

from __future__ import annotations

import numpy as np

from daaam_cli.cluster.regions import (
    deterministic_summary,
    farthest_point_sampling,
    place_regions,
    region_visits,
)
from daaam_cli.optimize.reconcile import FragmentRecord, reconcile


def _frag(fid, centre, size, frames, feat, t0):
    c = np.asarray(centre, float)
    h = np.asarray(size, float) / 2
    return FragmentRecord(fid, c, c - h, c + h, np.asarray(frames), np.asarray(feat, float),
                          [(f"desc {fid}", t0, t0 + 1)], [(t0, t0 + 1)], t0, t0 + 1, len(frames))


def test_same_object_in_two_windows_merges_with_history():
    a = _frag(0, [1, 1, 0.4], [0.5, 0.5, 0.9], [0, 1, 2], [1, 0, 0], 0.0)
    b = _frag(1, [1.05, 1.0, 0.42], [0.5, 0.5, 0.9], [50, 51], [0.95, 0.1, 0], 5.0)
    out = reconcile([a, b])
    assert len(out) == 1
    assert out[0].fragment_ids == [0, 1]
    assert [h[0] for h in out[0].history] == ["desc 0", "desc 1"]
    assert out[0].timeline == [(0.0, 1.0), (5.0, 6.0)]


def test_two_chairs_side_by_side_stay_two():
    # Identical features, touching boxes, seen together in frames 10-12: distinct objects.
    a = _frag(0, [0, 0, 0.45], [0.5, 0.5, 0.9], [10, 11, 12], [1, 0, 0], 0.0)
    b = _frag(1, [0.55, 0, 0.45], [0.5, 0.5, 0.9], [11, 12, 13], [1, 0, 0], 0.0)
    assert len(reconcile([a, b])) == 2


def test_chain_never_joins_covisible_fragments():
    a = _frag(0, [0, 0, 0], [0.4, 0.4, 0.4], [1, 2], [1, 0, 0], 0.0)
    b = _frag(1, [0.1, 0, 0], [0.4, 0.4, 0.4], [5, 6], [1, 0, 0], 1.0)
    c = _frag(2, [0.2, 0, 0], [0.4, 0.4, 0.4], [2, 3], [1, 0, 0], 2.0)  # co-visible with a
    out = reconcile([a, b, c])
    groups = sorted(sorted(o.fragment_ids) for o in out)
    assert all(not ({0, 2} <= set(g)) for g in groups)


def test_dissimilar_features_or_far_apart_do_not_merge():
    a = _frag(0, [0, 0, 0], [0.3, 0.3, 0.3], [1], [1, 0, 0], 0.0)
    b = _frag(1, [0.05, 0, 0], [0.3, 0.3, 0.3], [9], [0, 1, 0], 1.0)
    c = _frag(2, [3.0, 0, 0], [0.3, 0.3, 0.3], [20], [1, 0, 0], 2.0)
    assert len(reconcile([a, b, c])) == 3


def test_place_regions_split_two_rooms_by_features():
    # Two 3x3 grids of places joined by one edge; features differ per room.
    ids, xyz, feats, edges = [], [], [], []
    for room in range(2):
        for i in range(3):
            for j in range(3):
                pid = room * 9 + i * 3 + j
                ids.append(pid)
                xyz.append([room * 4 + i, j, 0])
                feats.append([1, 0.1 * i, 0] if room == 0 else [0, 0.1 * j, 1])
                if i > 0:
                    edges.append((pid - 3, pid))
                if j > 0:
                    edges.append((pid - 1, pid))
    edges.append((2 * 3 + 1, 9 + 1))  # the door
    mapping, modularity = place_regions(ids, np.array(xyz, float), np.array(feats, float), edges)
    assert len(set(mapping.values())) == 2 and modularity > 0.3
    assert len({mapping[p] for p in range(9)}) == 1 and len({mapping[p] for p in range(9, 18)}) == 1


def test_region_visits_and_fps_and_summary():
    t = np.arange(10.0)
    agent = np.array([[0, 0, 0]] * 4 + [[5, 0, 0]] * 3 + [[0, 0, 0]] * 3, float)
    visits = region_visits(t, agent, np.array([[0, 0, 0], [5, 0, 0]], float), np.array([0, 1]))
    assert visits == {0: [(0, 3), (7, 9)], 1: [(4, 6)]}
    feats = np.array([[1, 0], [0.99, 0.1], [0, 1], [0.7, 0.7]], float)
    order = farthest_point_sampling(feats, k=3)
    assert order[0] == 3 and len(set(order)) == 3
    assert "red mug" in deterministic_summary(["a red mug", "a red mug on the table"])


def _box_points(lo, hi, step=0.02):
    """Points on the surface of an axis-aligned box (a 2 cm voxel set, like the map's)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    axes = [np.arange(lo[k], hi[k] + 1e-9, step) for k in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    on = (np.isclose(g, lo) | np.isclose(g, hi)).any(axis=1)
    return g[on]


def _pfrag(fid, points, frames, feat, rgb, t0=0.0):
    pts = np.asarray(points, float)
    f = _frag(fid, (pts.min(0) + pts.max(0)) / 2, pts.max(0) - pts.min(0), frames, feat, t0)
    f.points_xyz = pts
    f.points_rgb = np.tile(np.asarray(rgb, np.uint8), (len(pts), 1))
    return f


def test_part_of_merges_covisible_leg_and_duplicate_track():
    # A whole table (top and legs) seen in frames 0-9; a leg fragment and a second track of the
    # top seen in the same frames, same colour (darker shading): parts of the one table.
    table = np.vstack([_box_points([0, 0, 0.72], [1.0, 0.6, 0.75]),
                       *(_box_points([x, y, 0], [x + 0.06, y + 0.06, 0.72])
                         for x in (0, 0.94) for y in (0, 0.54))])
    leg = _box_points([0, 0, 0], [0.06, 0.06, 0.72])
    top = _box_points([0.1, 0.1, 0.72], [0.9, 0.5, 0.75])
    out = reconcile([_pfrag(0, table, range(10), [1, 0, 0], [200, 170, 25]),
                     _pfrag(1, leg, range(3, 8), [0.95, 0.1, 0], [150, 128, 19]),
                     _pfrag(2, top, range(0, 10), [1, 0.05, 0], [205, 175, 26])])
    assert len(out) == 1 and sorted(out[0].fragment_ids) == [0, 1, 2]


def test_part_of_joins_a_chair_s_seat_and_legs_seen_from_behind():
    # The chair seen from the front: seat, back and front legs. Its seat and all four legs seen
    # from behind in other frames: the back legs are in no view of the first track, so only
    # about three quarters of the second fragment's points lie on the first. One chair.
    from daaam_cli.optimize.reconcile import ReconcileParams

    seat = _box_points([0, 0, 0.42], [0.45, 0.45, 0.46])
    back = _box_points([0, 0.41, 0.46], [0.45, 0.45, 0.9])
    legs = {(x, y): _box_points([x, y, 0], [x + 0.04, y + 0.04, 0.42]) for x in (0, 0.41) for y in (0, 0.41)}
    front = _pfrag(0, np.vstack([seat, back, legs[(0, 0)], legs[(0.41, 0)]]), range(0, 20), [1, 0, 0], [200, 30, 30])
    behind = _pfrag(1, np.vstack([seat[seat[:, 2] < 0.43], *legs.values()]), range(10, 30), [0.98, 0.1, 0],
                    [200, 30, 30], t0=1.0)
    no_twins = dict(twin_min_overlap=0.0)  # seen together in frames 10-19: the part-of test decides
    assert [sorted(o.fragment_ids) for o in reconcile([front, behind], ReconcileParams(**no_twins))] == [[0, 1]]
    # the former threshold (0.8) left it a second node
    assert len(reconcile([front, behind], ReconcileParams(part_min_attached_fraction=0.8, **no_twins))) == 2


def test_part_of_joins_a_part_of_another_shade_that_lies_all_on_its_parent():
    # A monitor (screen and foot) and its foot tracked alone in the monitor's shadow: another shade of
    # cyan (chromaticity 0.04 off, over part_max_chroma_diff), the same look (feature), every point on
    # the monitor. One monitor. A look that differs (feature) or a colour further off stays apart.
    from daaam_cli.optimize.reconcile import ReconcileParams

    screen = _box_points([0, 0, 0.85], [0.5, 0.05, 1.2])
    foot = _box_points([0.2, 0.0, 0.75], [0.3, 0.1, 0.85])
    monitor = _pfrag(0, np.vstack([screen, foot]), range(10), [1, 0, 0], [40, 200, 200])
    alone = _pfrag(1, foot, range(10), [0.998, 0.06, 0], [60, 200, 190])
    params = ReconcileParams(twin_min_overlap=0.0)
    assert len(reconcile([monitor, alone], params)) == 1
    assert len(reconcile([monitor, alone], ReconcileParams(twin_min_overlap=0.0, part_shade_min_cosine=2.0))) == 2
    alone.feature = np.array([0.9, 0.44, 0])
    assert len(reconcile([monitor, alone], params)) == 2
    alone.feature = np.array([0.998, 0.06, 0])
    alone.points_rgb[:] = [90, 200, 160]  # 0.1 off: another colour, not a shade
    assert len(reconcile([monitor, alone], params)) == 2


def test_a_piece_described_otherwise_joins_when_its_colour_and_brightness_agree_and_it_lies_all_on_it():
    # A bottle's top tracked alone as 22 points: "an orange tall object about 6 cm tall" against the
    # bottle's "0.26 m tall" look (cosine 0.79, below part_min_cosine), every point on the bottle, the
    # same orange. One bottle. A white pillow on a black bed (one chromaticity, grey) stays apart, as
    # does a piece whose look differs more, or any with the rule off.
    from daaam_cli.optimize.reconcile import ReconcileParams

    bottle = _pfrag(0, _box_points([0, 0, 0.8], [0.08, 0.08, 1.08]), range(10), [1, 0, 0], [160, 82, 10])
    top = _pfrag(1, _box_points([0, 0, 1.02], [0.08, 0.08, 1.08]), range(20, 30), [0.79, 0.613, 0], [172, 89, 10])
    params = ReconcileParams(twin_min_overlap=0.0)
    assert len(reconcile([bottle, top], params)) == 1
    assert len(reconcile([bottle, top], ReconcileParams(twin_min_overlap=0.0, part_piece_min_cosine=0.8))) == 2
    top.feature = np.array([0.6, 0.8, 0])
    assert len(reconcile([bottle, top], params)) == 2
    top.feature = np.array([0.79, 0.613, 0])
    bottle.points_rgb[:], top.points_rgb[:] = [86, 86, 85], [177, 177, 177]  # black and white
    assert len(reconcile([bottle, top], params)) == 2
    top.points_rgb[:] = [95, 95, 94]  # a darker or lighter side of one black
    assert len(reconcile([bottle, top], params)) == 1


def test_part_of_keeps_chairs_side_by_side_and_mug_on_table_apart():
    # Two identical touching chairs seen together: only the shared edge is attached.
    chair_a = _box_points([0, 0, 0], [0.5, 0.5, 0.9])
    chair_b = _box_points([0.5, 0, 0], [1.0, 0.5, 0.9])
    out = reconcile([_pfrag(0, chair_a, range(5), [1, 0, 0], [200, 30, 30]),
                     _pfrag(1, chair_b, range(5), [1, 0, 0], [200, 30, 30])])
    assert len(out) == 2
    # A mug (same colour and feature, to test the geometry alone) standing on a table top:
    # only its base is near the top, and it sticks out of the top's box.
    table = _box_points([0, 0, 0.72], [1.0, 0.6, 0.75])
    mug = _box_points([0.4, 0.2, 0.75], [0.48, 0.28, 0.85])
    out = reconcile([_pfrag(0, table, range(5), [1, 0, 0], [200, 170, 25]),
                     _pfrag(1, mug, range(5), [1, 0, 0], [200, 170, 25])])
    assert len(out) == 2
    # A differently coloured fragment lying on the table's surface (a book) stays apart too.
    book = _box_points([0.3, 0.1, 0.75], [0.5, 0.35, 0.77])
    out = reconcile([_pfrag(0, table, range(5), [1, 0, 0], [200, 170, 25]),
                     _pfrag(1, book, range(5), [0.9, 0.3, 0], [30, 60, 200])])
    assert len(out) == 2


def test_part_of_joins_a_clean_track_to_its_leaky_twin_whatever_the_leak_s_colour():
    # A red mug tracked twice in the same frames: once cleanly, once with a corner of the blue
    # box beside it (a third of that track's points). The leak moves the leaky track's mean
    # colour far from red, but the leaky track lies mostly on the clean one: one mug.
    mug = _box_points([0.0, 0.0, 0.75], [0.09, 0.09, 0.85])
    corner = _box_points([0.09, 0.0, 0.75], [0.14, 0.09, 0.85])
    clean = _pfrag(0, mug, range(5), [1, 0, 0], [200, 30, 30])
    leaky = _pfrag(1, np.vstack([mug, corner]), range(5), [1, 0, 0], [200, 30, 30])
    leaky.points_rgb[len(mug):] = [30, 60, 200]
    from daaam_cli.optimize.reconcile import ReconcileParams

    assert len(reconcile([clean, leaky], ReconcileParams(twin_min_overlap=0.0))) == 1  # part-of alone
    # The clean track lies all on the leaky one, with its colour there and the leaky track's own
    # median colour: that joins them too. Without both exceptions (0; above 1: parts must lie all on
    # their parent for nothing) the colours must agree overall, and they do not.
    assert len(reconcile([clean, leaky], ReconcileParams(part_duplicate_min_share=0.0, twin_min_overlap=0.0))) == 1
    assert len(reconcile([clean, leaky], ReconcileParams(part_duplicate_min_share=0.0, twin_min_overlap=0.0,
                                                         part_whole_min_attached=1.5))) == 2


def test_a_second_look_joins_an_object_whose_part_was_seen_with_it():
    # A cabinet seen from the front (frames 0-9), its top tracked on its own later (frames 20-29, a part
    # of the cabinet), and a second look at the cabinet from the side in those frames, whose shade of blue
    # is not the front's (no twin). The top and the second look were seen together, but the top's points
    # lie on the second look: one surface, not two objects in one view, so all three are the cabinet.
    front = np.vstack([_box_points([0, 0, 0], [0.6, 0.02, 0.9]), _box_points([0, 0, 0.88], [0.6, 0.45, 0.9])])
    top = _box_points([0.05, 0.05, 0.88], [0.55, 0.4, 0.9])
    side = np.vstack([_box_points([0.58, 0, 0], [0.6, 0.45, 0.9]), _box_points([0, 0, 0.88], [0.6, 0.45, 0.9])])
    frags = [_pfrag(0, front, range(10), [1, 0, 0], [40, 60, 200]),
             _pfrag(1, top, range(20, 30), [0.95, 0.2, 0], [40, 61, 200], t0=20.0),
             _pfrag(2, side, range(20, 30), [0.97, 0.1, 0], [40, 80, 200], t0=20.0)]
    out = reconcile(frags)
    assert len(out) == 1 and sorted(out[0].fragment_ids) == [0, 1, 2]
    # the same, but the part seen with the second look is a leg the second look does not cover: two objects
    # in one view, so the second look stays apart
    leg = _box_points([0, 0, 0], [0.04, 0.04, 0.3])
    frags[1] = _pfrag(1, np.vstack([leg, front[:40]]), range(20, 30), [0.95, 0.2, 0], [40, 61, 200], t0=20.0)
    out = reconcile(frags)
    assert sorted(sorted(o.fragment_ids) for o in out) == [[0, 1], [2]]


def test_part_of_needs_points_and_skips_dynamic():
    table = _box_points([0, 0, 0.72], [1.0, 0.6, 0.75])
    top = _box_points([0.1, 0.1, 0.72], [0.9, 0.5, 0.75])
    a = _pfrag(0, table, range(5), [1, 0, 0], [200, 170, 25])
    b = _pfrag(1, top, range(5), [1, 0, 0], [200, 170, 25])
    b.dynamic = True
    assert len(reconcile([a, b])) == 2
    b.dynamic, b.points_xyz = False, None
    assert len(reconcile([a, b])) == 2


Z_UP = np.array([0.0, 0.0, 1.0])


def test_support_merge_joins_legs_of_another_colour_to_the_top_they_hold_up():
    # A red table top (seen whole) on four white legs, each its own fragment with its own
    # description and feature, all seen together: one table, described by its top.
    top = _pfrag(0, _box_points([0, 0, 0.70], [1.2, 0.7, 0.75]), range(10), [1, 0, 0], [200, 30, 30])
    top.descriptions = [("a red flat object about 1.2 m long", 0.0, 1.0)]
    legs = []
    for k, (x, y) in enumerate(((0, 0), (1.14, 0), (0, 0.64), (1.14, 0.64))):
        leg = _pfrag(1 + k, _box_points([x, y, 0.0], [x + 0.06, y + 0.06, 0.70]), range(10), [0, 1, 0],
                     [230, 230, 230], t0=0.5)
        leg.descriptions = [("a white thin object about 0.7 m tall", 0.5, 1.5)]
        legs.append(leg)
    # a bin standing under the table, 0.2 m below the top: not a leg
    bin_ = _pfrag(5, _box_points([0.5, 0.3, 0.0], [0.62, 0.42, 0.5]), range(10), [0, 0, 1], [40, 40, 200])
    frags = [top, *legs, bin_]
    assert len(reconcile(frags)) == 6  # without the floor: no support merge (colours differ)
    out = reconcile(frags, up_world=Z_UP, floor_height_m=0.0)
    assert sorted(len(o.fragment_ids) for o in out) == [1, 5]
    table = next(o for o in out if len(o.fragment_ids) == 5)
    assert table.description == "a red flat object about 1.2 m long"  # the top, not the latest leg
    assert len(table.history) == 5
    assert abs(table.bbox_min_xyz[2]) < 1e-9 and abs(table.bbox_max_xyz[2] - 0.75) <= 0.02  # 2 cm voxels
    # its feature leans to the top's (it has the most surface)
    assert table.feature @ np.array([1.0, 0, 0]) > table.feature @ np.array([0, 1.0, 0])
    # a leg standing beside a shelf board at its height is not held up by it
    board = _pfrag(6, _box_points([1.3, 0, 0.40], [1.9, 0.3, 0.42]), range(10), [0, 0, 1], [90, 60, 30])
    lone = _pfrag(7, _box_points([1.26, 0.1, 0.0], [1.3, 0.14, 0.60]), range(10), [0, 1, 0], [230, 230, 230])
    assert len(reconcile([board, lone], up_world=Z_UP, floor_height_m=0.0)) == 2


def test_support_merge_joins_a_lamp_s_pole_to_its_shade_and_centres_the_lamp_between_them():
    # A lamp's shade (0.3 m, 1.2-1.45 m up) and its pole (3 cm wide, from 0.27 m, where the map lost
    # the base, into the shade), each its own fragment, another shade of orange: one lamp, whose
    # centre lies halfway up (not at the shade, which has most of the surface).
    shade = _pfrag(0, _box_points([0, 0, 1.2], [0.3, 0.3, 1.45]), range(10), [1, 0, 0], [220, 120, 20])
    pole = _pfrag(1, _box_points([0.14, 0.14, 0.27], [0.16, 0.16, 1.22]), range(10), [0, 1, 0], [180, 90, 40])
    out = reconcile([shade, pole], up_world=Z_UP, floor_height_m=0.0)
    assert len(out) == 1
    assert abs(out[0].centroid_xyz[2] - (0.27 + 1.45) / 2) < 0.02
    np.testing.assert_allclose(out[0].centroid_xyz[:2], [0.15, 0.15], atol=0.03)
    from daaam_cli.optimize.reconcile import ReconcileParams

    # the former rule (legs only, on the floor) left the pole a second node
    assert len(reconcile([shade, pole], ReconcileParams(pole_min_aspect=1e9), up_world=Z_UP, floor_height_m=0.0)) == 2
    # a bottle (4:1) standing on a cabinet, its cap touching a shelf board above: not a pole
    board = _pfrag(2, _box_points([0, 0, 1.3], [0.6, 0.3, 1.32]), range(10), [0, 0, 1], [90, 60, 30])
    bottle = _pfrag(3, _box_points([0.2, 0.1, 0.98], [0.28, 0.18, 1.3]), range(10), [0, 1, 0], [30, 160, 40])
    assert len(reconcile([board, bottle], up_world=Z_UP, floor_height_m=0.0)) == 2


def test_object_seen_again_later_takes_its_latest_description():
    a = _frag(0, [1, 1, 0.4], [0.5, 0.5, 0.9], [0, 1, 2], [1, 0, 0], 0.0)
    b = _frag(1, [1.05, 1.0, 0.42], [0.5, 0.5, 0.9], [50, 51], [0.95, 0.1, 0], 30.0)
    a.points_xyz = np.zeros((500, 3))  # the earlier look saw more surface
    out = reconcile([a, b])
    assert len(out) == 1 and out[0].description == "desc 1"


def test_small_region_joins_the_neighbour_it_resembles_not_the_first_found():
    from daaam_cli.cluster.regions import edge_weights
    from daaam_cli.cluster.stage import absorb_small_regions

    # region 0 (gray office) — place 2 (beige, a small room) — region 1 (beige living room),
    # one edge to each side
    mapping = {0: 0, 1: 0, 2: 2, 3: 1, 4: 1}
    edges = [(0, 1), (1, 2), (2, 3), (3, 4)]
    area = {0: 4.0, 1: 4.0, 2: 1.0, 3: 4.0, 4: 4.0}
    gray, beige = [1.0, 0.0], [0.0, 1.0]
    feats = np.array([gray, gray, beige, beige, beige])
    w = edge_weights([0, 1, 2, 3, 4], feats, edges)
    assert w[(1, 2)] == 0.05 and w[(2, 3)] == 1.0
    out = absorb_small_regions(mapping, edges, area, 2.0, weights=w)
    assert out[2] == out[3] != out[1]
    # unweighted, a tie: the lower region id, deterministically
    out = absorb_small_regions(mapping, edges, area, 2.0)
    assert out[2] == out[1]
    # large enough: stays a region of its own
    assert len(set(absorb_small_regions(mapping, edges, area, 0.5, weights=w).values())) == 3


def _random_fragments(rng, n=60):
    frags = []
    for k in range(n):
        c = rng.uniform(0, 3, 3)
        size = rng.uniform(0.05, 1.2, 3) * (4.0 if k == 0 else 1.0)  # one large fragment sets the old radius
        pts = c + rng.uniform(-0.5, 0.5, (int(rng.integers(10, 200)), 3)) * size
        f = _frag(k, pts.mean(axis=0), size, rng.choice(50, 3, replace=False), rng.normal(size=4), float(k))
        f.bbox_min_xyz, f.bbox_max_xyz = pts.min(axis=0) + 0.01, pts.max(axis=0) + 0.01  # shifted, as after the factor graph
        f.points_xyz = pts.astype(np.float32)
        f.dynamic = bool(k % 17 == 3)
        frags.append(f)
    return frags


def test_merge_candidates_hold_every_pair_the_merge_test_accepts():
    from daaam_cli.optimize.reconcile import ReconcileParams, compatible, merge_candidates

    rng = np.random.default_rng(3)
    frags = _random_fragments(rng)
    p = ReconcileParams(min_cosine=-1.0)  # the geometry alone decides
    accepted = {(i, j) for i in range(len(frags)) for j in range(i + 1, len(frags))
                if compatible(frags[i], frags[j], p) is not None}
    candidates = list(merge_candidates(frags, p))
    assert candidates == sorted(candidates) and accepted <= set(candidates)
    assert len(accepted) > 10 and len(candidates) < len(frags) * (len(frags) - 1) / 4  # and it prunes


def test_point_shares_are_exact_where_they_matter():
    from scipy.spatial import cKDTree

    from daaam_cli.optimize.reconcile import PointSets

    rng = np.random.default_rng(5)
    frags = _random_fragments(rng, 30)
    sets = PointSets(frags, keep_trees=4)
    for a in range(len(frags)):
        for b in range(len(frags)):
            d, _ = cKDTree(np.asarray(frags[b].points_xyz, np.float64)).query(
                np.asarray(frags[a].points_xyz, np.float64), distance_upper_bound=0.1)
            exact = float(np.isfinite(d).mean())
            assert sets.share_near(a, b, 0.1) == exact
            for least in (0.3, 0.8):  # exact when at least `least`, else some value below it
                got = sets.share_near(a, b, 0.1, at_least=least)
                assert got == exact if exact >= least else got < least


def _table(x1=0.6, rgb=(238, 126, 19)):
    """A table's track: its top from x 0 to ``x1`` and two legs, orange, seen in frames 0-9."""
    pts = np.vstack([_box_points([0, 0, 0.72], [x1, 0.6, 0.76]),
                     *(_box_points([x, 0, 0], [x + 0.06, 0.06, 0.72]) for x in (0.0, x1 - 0.06))])
    return _pfrag(0, pts, range(10), [1, 0, 0], rgb)


def test_the_rest_of_a_table_top_beside_the_table_s_track_joins_it():
    # The table's track covered its top up to x 0.6; another track, seen in the same frames, the
    # rest of the top (x 0.6-1.0): flat, in the top's plane, of its colour, touching it along one
    # edge only (too little for part-of): one table. (x 0.6-0.84: a parent has more points than its part.)
    from daaam_cli.optimize.reconcile import ReconcileParams

    rest = _pfrag(1, _box_points([0.62, 0.1, 0.72], [0.84, 0.3, 0.74]), range(10), [1, 0, 0], [238, 126, 19])
    up = np.array([0.0, 0.0, 1.0])
    assert len(reconcile([_table(), rest], up_world=up, floor_height_m=0.0)) == 1
    assert len(reconcile([_table(), rest], ReconcileParams(coplanar_min_attached=0.0), up_world=up,
                         floor_height_m=0.0)) == 2
    # in another colour (a blue tray beside it), raised out of the plane (a shelf board 10 cm above)
    # or not flat (a cabinet of the table's colour and height beside it), it stays apart
    blue = _pfrag(1, _box_points([0.62, 0.1, 0.72], [0.84, 0.3, 0.74]), range(10), [1, 0, 0], [30, 60, 200])
    board = _pfrag(1, _box_points([0.62, 0.1, 0.82], [0.84, 0.3, 0.84]), range(10), [1, 0, 0], [238, 126, 19])
    cabinet = _pfrag(1, _box_points([1.02, 0, 0.0], [1.24, 0.6, 0.75]), range(10), [1, 0, 0], [238, 126, 19])
    for other in (blue, board, cabinet):
        assert len(reconcile([_table(1.0), other] if other is cabinet else [_table(), other], up_world=up,
                             floor_height_m=0.0)) == 2
    # nor does a neighbour of its size (two magazines side by side): the parent spreads twice as wide
    magazine = _pfrag(0, _box_points([0.0, 0.1, 0.72], [0.3, 0.3, 0.74]), range(10), [1, 0, 0], [238, 126, 19])
    other = _pfrag(1, _box_points([0.32, 0.1, 0.72], [0.56, 0.3, 0.74]), range(10), [1, 0, 0], [238, 126, 19])
    assert len(reconcile([magazine, other], up_world=up, floor_height_m=0.0)) == 2
    assert len(reconcile([magazine, other], ReconcileParams(coplanar_min_parent_ratio=1.0), up_world=up,
                         floor_height_m=0.0)) == 1


def test_a_leaky_track_of_a_table_top_joins_the_table_and_the_box_it_took_in_stays_a_box():
    # A second track of the table's top (frames 0-9, with the table) that took in a corner of the
    # blue box on it: its mean colour is the box's and the table's mixed, its median the table's,
    # and it lies all on the table: part of the table. The box keeps its own track.
    from daaam_cli.core.classes import mean_chromaticity

    table = _table(1.0)
    top = _box_points([0.0, 0.0, 0.76], [0.5, 0.6, 0.76])  # the top face the table track also holds
    box_pts = _box_points([0.1, 0.1, 0.78], [0.4, 0.4, 0.84])
    corner = box_pts[(box_pts[:, 0] < 0.15) & (box_pts[:, 2] < 0.81)]  # what the leaky track took in
    leaky = _pfrag(1, np.vstack([top, corner]), range(10), [0.95, 0.3, 0], [238, 126, 19])  # not a shade
    leaky.points_rgb[len(top):] = [30, 60, 200]
    assert 0.05 < len(corner) / len(leaky.points_xyz) < 0.1
    assert np.abs(mean_chromaticity(leaky.points_rgb) - mean_chromaticity(table.points_rgb)).max() > 0.04
    box = _pfrag(2, box_pts, range(10), [0.9, 0.3, 0], [30, 60, 200])
    out = reconcile([table, leaky, box])
    assert sorted(o.fragment_ids for o in out) == [[0, 1], [2]]
    from daaam_cli.optimize.reconcile import ReconcileParams

    assert len(reconcile([table, leaky, box], ReconcileParams(part_whole_min_attached=1.5))) == 3  # by mean colour
