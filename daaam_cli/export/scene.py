"""What the 3D viewers show, built once from a run: the Rerun and Foxglove writers draw the same scene.

A :class:`SceneView` holds everything in world coordinates and in seconds from the recording's
start (the scene graph's ``t_s``): the background mesh, objects with their boxes, labels and
observation intervals (dynamic objects with their trajectories), places and their edges, regions,
the camera's path with its intrinsics, and optionally every N-th colour frame with the masks of the
objects it shows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from daaam_cli.artifacts import layout
from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.core.types import CameraIntrinsics
from daaam_cli.export.labels import short_label

# tab20, as 8-bit RGB: objects cycle through it by id, regions by their order
PALETTE = np.array([
    (31, 119, 180), (174, 199, 232), (255, 127, 14), (255, 187, 120), (44, 160, 44), (152, 223, 138),
    (214, 39, 40), (255, 152, 150), (148, 103, 189), (197, 176, 213), (140, 86, 75), (196, 156, 148),
    (227, 119, 194), (247, 182, 210), (127, 127, 127), (199, 199, 199), (188, 189, 34), (219, 219, 141),
    (23, 190, 207), (158, 218, 229)], dtype=np.uint8)


@dataclass
class ObjectView:
    id: int
    label: str  # class or short noun phrase (what a viewer prints next to the box)
    description: str
    class_name: str | None
    center_xyz: np.ndarray  # (3,) world, m: the box centre
    half_size_xyz: np.ndarray  # (3,) m, along the world axes
    intervals_s: list[tuple[float, float]]  # when it was observed
    color_rgb: np.ndarray  # (3,) uint8
    dynamic: bool = False
    num_observations: int = 0
    path_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # dynamic objects: trajectory times
    path_xyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # box centre along the trajectory

    def shown(self, start_s: float, end_s: float) -> list[tuple[float, np.ndarray]]:
        """(time, box centre) to draw over one observation interval: its start, then (dynamic objects)
        every trajectory sample after it up to its end, each at the latest sample at or before it."""
        if not self.dynamic:
            return [(start_s, self.center_xyz)]
        k = int(np.searchsorted(self.path_t_s, start_s, side="right")) - 1
        return [(start_s, self.path_xyz[max(k, 0)])] + [
            (float(t), xyz) for t, xyz in zip(self.path_t_s, self.path_xyz, strict=True) if start_s < t <= end_s]


@dataclass
class RegionView:
    id: int
    name: str
    center_xyz: np.ndarray
    color_rgb: np.ndarray
    place_ids: list[int]


@dataclass
class FrameImage:
    frame_index: int
    t_s: float
    jpeg: bytes
    object_ids: np.ndarray  # (H, W) uint16: the object a pixel's fragment belongs to, 0 = none
    width: int
    height: int


@dataclass
class SceneView:
    objects: list[ObjectView]
    place_ids: np.ndarray  # (P,)
    place_xyz: np.ndarray  # (P, 3)
    place_rgb: np.ndarray  # (P, 3) uint8, the region's colour (grey outside regions)
    edges_xyz: np.ndarray  # (E, 2, 3)
    regions: list[RegionView]
    camera_t_s: np.ndarray  # (N,) seconds from the start, one per frame
    T_world_cam: np.ndarray  # (N, 4, 4) camera to world, OpenCV axes
    intrinsics: CameraIntrinsics | None
    mesh_xyz: np.ndarray | None = None  # (V, 3)
    mesh_triangles: np.ndarray | None = None  # (T, 3) int
    mesh_rgb: np.ndarray | None = None  # (V, 3) uint8
    images: list[FrameImage] = field(default_factory=list)
    time_origin_ns: int = 0
    up_world: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    @property
    def span_s(self) -> tuple[float, float]:
        """First and last time anything in the scene happens (the camera's path, else the objects)."""
        if len(self.camera_t_s):
            return float(self.camera_t_s[0]), float(self.camera_t_s[-1])
        times = [t for o in self.objects for iv in o.intervals_s for t in iv]
        return (min(times), max(times)) if times else (0.0, 0.0)

    def change_times_s(self) -> list[float]:
        """Every time an object appears, disappears or moves, sorted."""
        times = {t for o in self.objects for iv in o.intervals_s for t in iv}
        times.update(float(t) for o in self.objects for t in o.path_t_s)
        return sorted(times)


def object_views(graph: SceneGraph) -> list[ObjectView]:
    views = []
    for o in graph.objects:
        lo, hi = np.asarray(o.bbox_min_xyz, np.float64), np.asarray(o.bbox_max_xyz, np.float64)
        center = (lo + hi) / 2
        intervals = [(float(s), float(e)) for s, e in o.observation_timeline] or [(o.first_seen_s, o.last_seen_s)]
        path_t = np.asarray([row[0] for row in o.trajectory], np.float64)
        # the trajectory follows the object's position; its box keeps the offset to the box centre
        offset = center - np.asarray(o.position_xyz, np.float64)
        path_xyz = np.asarray([row[1:4] for row in o.trajectory], np.float64).reshape(-1, 3) + offset
        views.append(ObjectView(o.id, short_label(o), o.description, o.class_name, center, (hi - lo) / 2,
                                intervals, PALETTE[o.id % len(PALETTE)], bool(o.dynamic and len(path_t)),
                                int(o.num_observations), path_t, path_xyz))
    return views


def graph_scene(graph: SceneGraph) -> SceneView:
    """The scene of a graph alone (no mesh, camera or images): objects, places, edges, regions."""
    regions = []
    region_color = {}
    place_xyz = {p.id: np.asarray(p.position_xyz, np.float64) for p in graph.places}
    for k, r in enumerate(graph.regions):
        region_color[r.id] = PALETTE[(2 * k) % len(PALETTE)]
        pts = [place_xyz[pid] for pid in r.place_ids if pid in place_xyz]
        if r.position_xyz is not None:
            center = np.asarray(r.position_xyz, np.float64)
        else:
            center = np.mean(pts, axis=0) if pts else np.zeros(3)
        regions.append(RegionView(r.id, r.name or f"region {r.id}", center, region_color[r.id], list(r.place_ids)))
    grey = np.array([150, 150, 150], np.uint8)
    ids = np.asarray([p.id for p in graph.places], np.int64)
    xyz = np.asarray([place_xyz[i] for i in ids], np.float64).reshape(-1, 3)
    rgb = np.asarray([region_color.get(p.region_id, grey) for p in graph.places], np.uint8).reshape(-1, 3)
    edges = np.asarray([(place_xyz[a], place_xyz[b]) for a, b in graph.place_edges
                        if a in place_xyz and b in place_xyz], np.float64).reshape(-1, 2, 3)
    agent_t = np.asarray([a.t_s for a in graph.agent], np.float64)
    T = np.tile(np.eye(4), (len(graph.agent), 1, 1))
    for k, a in enumerate(graph.agent):
        T[k, :3, 3] = a.position_xyz
    return SceneView(object_views(graph), ids, xyz, rgb, edges, regions, agent_t, T, None,
                     time_origin_ns=int(graph.time_origin_ns), up_world=np.asarray(graph.up_world, np.float64))


def load_mesh(path: Path, max_triangles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The background mesh (vertices, triangles, 8-bit colours), decimated to ``max_triangles``."""
    if not path.is_file():
        return None
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    if len(mesh.triangles) == 0:
        return None
    if max_triangles > 0 and len(mesh.triangles) > max_triangles:
        mesh = mesh.simplify_quadric_decimation(max_triangles)
    xyz = np.asarray(mesh.vertices, np.float64)
    tri = np.asarray(mesh.triangles, np.int64)
    if mesh.has_vertex_colors():
        rgb = (np.clip(np.asarray(mesh.vertex_colors), 0, 1) * 255).round().astype(np.uint8)
    else:
        rgb = np.full((len(xyz), 3), 180, np.uint8)
    return xyz, tri, rgb


def frame_images(run_path: Path, graph: SceneGraph, every_n: int) -> list[FrameImage]:
    """Every ``every_n``-th colour frame as JPEG, with the object id of each fragment's mask."""
    import cv2

    from daaam_cli.artifacts import map_tables as mt
    from daaam_cli.artifacts.frames import FrameReader
    from daaam_cli.artifacts.parquet_io import read_table

    reader = FrameReader(run_path / layout.FRAMES)
    obs = read_table(run_path / layout.MAP_OBSERVATIONS, mt.OBS_FORMAT, mt.MAJOR,
                     columns=["frame_index", "fragment_id", "mask_box", "mask_png"]).to_pydict()
    object_of = {fid: o.id for o in graph.objects for fid in o.fragment_ids}
    by_frame: dict[int, list[int]] = {}
    for row, f in enumerate(obs["frame_index"]):
        by_frame.setdefault(int(f), []).append(row)
    images = []
    for index in range(0, reader.num_frames, max(1, every_n)):
        frame = reader.get(index)
        h, w = frame.rgb.shape[:2]
        ids = np.zeros((h, w), np.uint16)
        for row in by_frame.get(index, []):
            oid = object_of.get(int(obs["fragment_id"][row]))
            if oid is None:
                continue
            mask = mt.decode_mask(obs["mask_box"][row], obs["mask_png"][row], h, w)
            ids[mask] = oid + 1  # 0 stays "no object"
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 85])
        t_s = (frame.stamp_ns - graph.time_origin_ns) / 1e9
        images.append(FrameImage(index, t_s, jpeg.tobytes() if ok else b"", ids, w, h))
    return images


def build_scene(run_path: Path, graph: SceneGraph, images_every: int = 0, max_triangles: int = 200_000) -> SceneView:
    """The whole scene of a run: the graph's, plus the background mesh, the camera path, and images."""
    from daaam_cli.artifacts.frames import iter_frames, read_poses

    view = graph_scene(graph)
    mesh = load_mesh(run_path / layout.MAP_BACKGROUND_MESH, max_triangles)
    if mesh is not None:
        view.mesh_xyz, view.mesh_triangles, view.mesh_rgb = mesh
    frames = run_path / layout.FRAMES
    if frames.is_file():
        stamps, T = read_poses(frames)
        view.camera_t_s = (stamps - graph.time_origin_ns) / 1e9
        view.T_world_cam = T
        first = next(iter_frames(frames, with_images=False, stop=1), None)
        view.intrinsics = first.intrinsics if first is not None else None
        if images_every > 0:
            view.images = frame_images(run_path, graph, images_every)
    return view

