"""Objects without depth (daaam_cli.mapping.depthless): detections whose boxes the depth leaves
empty become rays, and the rays of one object from several views meet at it."""

from __future__ import annotations

import numpy as np
import pytest

from daaam_cli.core.types import CameraIntrinsics, RGBDFrame
from daaam_cli.mapping.depthless import (
    BoxRay,
    DepthlessConfig,
    box_rays,
    depthless_fragment,
    stand_in_points,
    triangulate,
)

K = CameraIntrinsics(fx=300.0, fy=300.0, cx=160.0, cy=120.0, width=320, height=240)
SINK_XYZ = np.array([0.2, 0.1, 2.5])  # world = camera axes at the start (z forward, y down)


def _pose(x_m: float, yaw_deg: float = 0.0) -> np.ndarray:
    a = np.radians(yaw_deg)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    T[:3, 3] = [x_m, 0.0, 0.0]
    return T


def _box_of(point_xyz: np.ndarray, T_world_cam: np.ndarray, half_px: float = 20.0) -> np.ndarray:
    p = np.linalg.inv(T_world_cam) @ np.append(point_xyz, 1.0)
    u, v = K.fx * p[0] / p[2] + K.cx, K.fy * p[1] / p[2] + K.cy
    return np.array([[u - half_px, v - half_px * 0.6, u + half_px, v + half_px * 0.6]], np.float32)


def _frame(index: int, T: np.ndarray, hole: np.ndarray | None = None) -> RGBDFrame:
    """A wall 3.5 m ahead (depth everywhere) with no depth inside ``hole`` (x0, y0, x1, y1)."""
    depth = np.full((K.height, K.width), 3.5, np.float32)
    rgb = np.full((K.height, K.width, 3), 90, np.uint8)
    if hole is not None:
        x0, y0 = (int(np.floor(v)) for v in hole[:2])
        x1, y1 = (int(np.ceil(v)) for v in hole[2:])
        depth[y0:y1, x0:x1] = 0.0
        rgb[y0:y1, x0:x1] = (200, 200, 205)  # a steel basin
    return RGBDFrame(index=index, stamp_ns=index * 100_000_000, T_world_cam=T, intrinsics=K, rgb=rgb, depth_m=depth)


def _rays(points: list[np.ndarray], poses: list[np.ndarray], class_id: int = 71, start: int = 0) -> list[BoxRay]:
    out = []
    for k, T in enumerate(poses):
        for p in points:
            box = _box_of(p, T)
            f = _frame(start + k, T, box[0])
            out += box_rays(f, box, np.array([class_id]), np.array([0.5]), np.zeros(f.depth_m.shape, bool),
                            DepthlessConfig())
    return out


def test_a_box_the_depth_leaves_empty_is_a_ray_through_the_object():
    T = _pose(0.3, 5.0)
    box = _box_of(SINK_XYZ, T)
    f = _frame(0, T, box[0])
    cfg = DepthlessConfig()
    (ray,) = box_rays(f, box, np.array([71]), np.array([0.5]), np.zeros(f.depth_m.shape, bool), cfg)
    rel = SINK_XYZ - ray.origin_xyz
    assert np.linalg.norm(rel - (rel @ ray.direction_xyz) * ray.direction_xyz) < 0.01
    assert ray.grid_rgb.shape == (cfg.grid ** 2, 3) and (ray.grid_rgb == (200, 200, 205)).all()
    claimed = np.zeros(f.depth_m.shape, bool)
    assert not box_rays(_frame(0, T), box, np.array([71]), np.array([0.5]), claimed, cfg), "depth there: no ray"
    assert not box_rays(f, box, np.array([71]), np.array([0.2]), claimed, cfg), "not confident enough"
    held = claimed.copy()
    x0, y0, x1, y1 = (int(v) for v in box[0])
    held[y0:y1, x0:x1] = True
    assert not box_rays(f, box, np.array([71]), np.array([0.5]), held, cfg), "a tracked segment holds it"
    cut = np.array([[0.0, 50.0, 40.0, 80.0]], np.float32)
    assert not box_rays(_frame(0, T, cut[0]), cut, np.array([71]), np.array([0.5]), claimed, cfg), "cut by the border"
    assert not box_rays(f, box, np.array([71]), np.array([0.5]), claimed, DepthlessConfig(enabled=False))


def test_rays_from_several_views_meet_at_the_object():
    poses = [_pose(x, yaw) for x, yaw in zip(np.linspace(-0.6, 0.6, 7), np.linspace(-8, 8, 7), strict=True)]
    rays = _rays([SINK_XYZ], poses)
    (obj,) = triangulate(rays, DepthlessConfig())
    assert np.linalg.norm(obj.position_xyz - SINK_XYZ) < 0.03
    assert len(rays) >= 6 and len(obj.rays) == len(rays) and obj.parallax_deg > 15 and obj.class_id == 71
    pts, rgb = stand_in_points(obj)
    assert np.linalg.norm(pts.mean(axis=0) - SINK_XYZ) < 0.05 and (rgb == (200, 200, 205)).all()
    # the stand-in is as wide as the box says: 40 px at ~2.5 m with fx 300 is ~0.33 m
    assert 0.25 < np.ptp(pts[:, 0]) < 0.45
    frag = depthless_fragment(obj, 12, 40)
    assert frag.depthless and not frag.is_dynamic and frag.num_obs == len(rays) and frag.fragment_id == 12
    assert np.linalg.norm(frag.centroid_xyz - SINK_XYZ) < 0.05


def test_no_object_without_parallax_or_enough_views():
    ahead = [_pose(0.0) for _ in range(8)]  # a camera that only turns in place: the rays are one line
    assert triangulate(_rays([SINK_XYZ], ahead), DepthlessConfig()) == []
    few = [_pose(x) for x in (-0.6, 0.0, 0.6)]
    assert triangulate(_rays([SINK_XYZ], few), DepthlessConfig()) == []
    assert len(triangulate(_rays([SINK_XYZ], few), DepthlessConfig(min_views=3))) == 1


def test_two_objects_of_one_class_stay_two_and_stray_rays_make_none():
    other = SINK_XYZ + np.array([-0.9, 0.0, 0.4])
    poses = [_pose(x) for x in np.linspace(-0.8, 0.8, 8)]
    rays = _rays([SINK_XYZ, other], poses)
    rng = np.random.default_rng(3)
    for k in range(6):  # single detections in other places, each seen once
        rays += _rays([SINK_XYZ + rng.uniform(-1.5, 1.5, 3) * [1, 0.3, 0.3]], [_pose(rng.uniform(-1, 1), 10)], start=50 + k)
    found = triangulate(rays, DepthlessConfig())
    assert len(found) == 2
    got = sorted((o.position_xyz for o in found), key=lambda p: p[0])
    assert np.linalg.norm(got[0] - other) < 0.05 and np.linalg.norm(got[1] - SINK_XYZ) < 0.05
    # another class at the same place is another object
    assert {o.class_id for o in triangulate(rays + _rays([SINK_XYZ], poses, class_id=62), DepthlessConfig())} == {
        71, 62}


class _SinkDetector:
    """Detects the sink wherever it projects (a stand-in for the detector on a steel basin)."""

    classes = tuple(f"class{i}" for i in range(80))

    def detect(self, rgb):
        from daaam_cli.models.detector import Detections

        ys, xs = np.nonzero((rgb == (200, 200, 205)).all(axis=2))
        if not len(xs):
            return Detections.empty(self.classes)
        box = np.array([[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]], np.float32)
        return Detections(box, np.array([71], np.int32), np.array([0.45], np.float32), self.classes)


@pytest.mark.parametrize("enabled", [True, False])
def test_the_map_step_makes_a_fragment_with_its_boxes_and_class_votes(enabled):
    from daaam_cli.mapping.pipeline import MapStep
    from daaam_cli.mapping.stage_config import MapConfig

    cfg = MapConfig(depthless=DepthlessConfig(enabled=enabled))
    step = MapStep(cfg, up_world=np.array([0.0, -1.0, 0.0]))
    step.preparer.detector = _SinkDetector()
    step.preparer.detector_status = {"ran": True}
    for k, x in enumerate(np.linspace(-0.6, 0.6, 18)):
        T = _pose(float(x), float(x) * 10)
        step.step(_frame(k, T, _box_of(SINK_XYZ, T)[0]))
    result = step.finish()
    frags = [f for f in result.fragments if f.depthless]
    assert result.depthless == len(frags) == (1 if enabled else 0)
    if not enabled:
        return
    (frag,) = frags
    assert np.linalg.norm(frag.centroid_xyz - SINK_XYZ) < 0.05
    assert frag.num_obs == 6  # the detector runs on every 3rd frame
    rows = [r for r in result.observations if result.track_to_fragment.get(r.track_id) == frag.fragment_id]
    assert len(rows) == 6 and all(r.area_px > 0 and r.mask_png for r in rows)
    votes = [v for v in result.class_votes if v[0] == frag.fragment_id]
    assert len(votes) == 6 and {v[2] for v in votes} == {71}


def test_the_7scenes_sink_the_depth_has_nothing_of_is_placed_by_its_rays():
    """The kitchen's steel sink sits in a black counter top: the Kinect measured neither. The
    detector names it, weakly (0.31-0.55), in the map's detector frames 201-234 and 585-618;
    its rays meet within 0.15 m of the hand-labelled sink (benchmarks/data). The detector's
    'sinks' on a white stand on the other counter have depth, so they give no rays."""
    from conftest import shared_data
    from frames_7scenes import load_frame
    from test_detector import model_file

    from daaam_cli.models.yolox_detector import YoloxDetector

    root = shared_data("7scenes_redkitchen_tsdf")
    detector = YoloxDetector(model_file())
    cfg = DepthlessConfig()
    rays = []
    for index in [*range(201, 235, 3), *range(585, 619, 3), *range(684, 703, 3)]:
        frame = load_frame(root, index)
        dets = detector.detect(frame.rgb)
        rays += box_rays(frame, dets.boxes_xyxy, dets.class_ids, dets.scores, np.zeros(frame.depth_m.shape, bool),
                         cfg)
    sink = detector.classes.index("sink")
    found = [o for o in triangulate(rays, cfg) if o.class_id == sink]
    assert len(found) == 1
    labelled = np.array([-1.209, -0.767, 2.827])  # eval_real's back-projection of the click on frame 600
    assert np.linalg.norm(found[0].position_xyz - labelled) < 0.15
    assert {r.frame_index for r in found[0].rays} <= {*range(201, 235), *range(585, 619)}


def test_a_depthless_object_keeps_its_flag_in_the_scene_graph_its_schema_graphml_and_the_tools():
    import json
    from pathlib import Path

    import jsonschema

    from daaam_cli.core.scene_graph import ObjectNode, SceneGraph
    from daaam_cli.export.formats import to_networkx
    from daaam_cli.query import tools

    sink = ObjectNode(0, "a white sink", SINK_XYZ, SINK_XYZ - 0.2, SINK_XYZ + 0.2, 6.7, 20.6, [(6.7, 20.6)],
                      class_name="sink", class_score=1.0, class_votes={"sink": 4.0}, depthless=True)
    mug = ObjectNode(1, "a white cup", np.zeros(3), -np.ones(3) * 0.05, np.ones(3) * 0.05, 0.0, 3.0, [(0.0, 3.0)])
    graph = SceneGraph([sink, mug], [], [], [], [])
    data = json.loads(json.dumps(graph.to_dict()))
    assert [o["depthless"] for o in data["objects"]] == [True, False]
    schema = json.loads((Path(__file__).resolve().parents[1] / "docs" / "scene_graph.schema.json").read_text())
    assert not list(jsonschema.Draft202012Validator(schema).iter_errors(data))
    assert [o.depthless for o in SceneGraph.from_dict(data).objects] == [True, False]
    older = {**data, "objects": [{k: v for k, v in o.items() if k != "depthless"} for o in data["objects"]]}
    assert not any(o.depthless for o in SceneGraph.from_dict(older).objects)  # 1.2 files: measured
    assert to_networkx(graph).nodes["object:0"]["depthless"] is True
    assert tools.object_record(sink)["depthless"] is True
