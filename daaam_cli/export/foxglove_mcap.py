"""The scene as Foxglove messages: an MCAP file (``scene_graph.mcap``), or a live WebSocket server.

The same scene as the Rerun file, in Foxglove's published schemas (protobuf), all in the ``world``
frame, message times on the recording's own clock:

* ``/daaam/mesh`` — ``foxglove.SceneUpdate``: the background mesh (one triangle list);
* ``/daaam/objects`` — ``SceneUpdate``: entity ``object/<id>`` (box, label, description metadata)
  added when the object is observed, deleted when it is not; dynamic objects move;
* ``/daaam/places``, ``/daaam/regions`` — places (coloured by region) and traversable edges;
  regions as labelled markers;
* ``/daaam/trajectory`` — the camera's path as a line strip;
* ``/tf`` — ``foxglove.FrameTransform`` world → camera for every frame;
* ``/camera/calibration``, ``/camera/image/compressed`` — the pinhole and (optional) JPEG frames.

Needs the ``foxglove`` extra (``foxglove-sdk``).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.atomic import atomic_path
from daaam_cli.core.geometry import matrix_to_quat_wxyz
from daaam_cli.errors import ConfigError
from daaam_cli.export.scene import ObjectView, SceneView

WORLD, CAMERA = "world", "camera"
TOPICS = {"mesh": "/daaam/mesh", "objects": "/daaam/objects", "places": "/daaam/places",
          "regions": "/daaam/regions", "trajectory": "/daaam/trajectory", "tf": "/tf",
          "calibration": "/camera/calibration", "image": "/camera/image/compressed"}


def import_foxglove() -> Any:
    try:
        import foxglove
        import foxglove.messages  # noqa: F401
    except ImportError:
        raise ConfigError("the Foxglove export and view need foxglove-sdk: pip install 'daaam[foxglove]'") from None
    return foxglove


class Channels:
    """One channel per topic, bound to a Foxglove context (an MCAP writer's, or a server's)."""

    def __init__(self, context: Any):
        fg = import_foxglove()
        from foxglove import channels as ch

        self.fg = fg
        self.scene = {k: ch.SceneUpdateChannel(TOPICS[k], context=context)
                      for k in ("mesh", "objects", "places", "regions", "trajectory")}
        self.tf = ch.FrameTransformChannel(TOPICS["tf"], context=context)
        self.calibration = ch.CameraCalibrationChannel(TOPICS["calibration"], context=context)
        self.image = ch.CompressedImageChannel(TOPICS["image"], context=context)


# -- message builders -------------------------------------------------------------------------

@functools.cache
def _m() -> Any:
    return import_foxglove().messages


def stamp(ns: int) -> Any:
    return _m().Timestamp(sec=int(ns // 1_000_000_000), nsec=int(ns % 1_000_000_000))


def _color(rgb: Iterable[int], a: float = 1.0) -> Any:
    r, g, b = (float(c) / 255.0 for c in rgb)
    return _m().Color(r=r, g=g, b=b, a=a)


def _pose(xyz: Iterable[float], quat_xyzw: Iterable[float] = (0.0, 0.0, 0.0, 1.0)) -> Any:
    m = _m()
    x, y, z = (float(v) for v in xyz)
    qx, qy, qz, qw = (float(v) for v in quat_xyzw)
    return m.Pose(position=m.Vector3(x=x, y=y, z=z), orientation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))


def _point(xyz: Iterable[float]) -> Any:
    x, y, z = (float(v) for v in xyz)
    return _m().Point3(x=x, y=y, z=z)


def object_entity(o: ObjectView, center_xyz: np.ndarray, stamp_ns: int, up_world: np.ndarray) -> Any:
    """An object's box, with its label floating above it and its description as metadata."""
    m = _m()
    size = 2 * np.maximum(o.half_size_xyz, 0.005)
    top = np.asarray(center_xyz) + np.asarray(up_world) * (float(np.abs(o.half_size_xyz) @ np.abs(up_world)) + 0.05)
    return m.SceneEntity(
        timestamp=stamp(stamp_ns), frame_id=WORLD, id=f"object/{o.id}",
        cubes=[m.CubePrimitive(pose=_pose(center_xyz), size=m.Vector3(x=float(size[0]), y=float(size[1]),
                                                                      z=float(size[2])),
                               color=_color(o.color_rgb, 0.45))],
        texts=[m.TextPrimitive(pose=_pose(top), billboard=True, font_size=14.0, scale_invariant=True,
                               color=_color((255, 255, 255)), text=f"{o.id}: {o.label}")],
        metadata=[m.KeyValuePair(key="description", value=o.description),
                  m.KeyValuePair(key="class_name", value=o.class_name or "")])


def delete_entity(entity_id: str, stamp_ns: int) -> Any:
    m = _m()
    return m.SceneEntityDeletion(timestamp=stamp(stamp_ns), type=m.SceneEntityDeletionType.MatchingId, id=entity_id)


def mesh_update(view: SceneView, stamp_ns: int) -> Any | None:
    if view.mesh_xyz is None:
        return None
    m = _m()
    points = [_point(p) for p in view.mesh_xyz]
    colors = [_color(c) for c in view.mesh_rgb]
    tri = m.TriangleListPrimitive(pose=_pose((0, 0, 0)), points=points, colors=colors,
                                  indices=[int(i) for i in view.mesh_triangles.reshape(-1)])
    return m.SceneUpdate(entities=[m.SceneEntity(timestamp=stamp(stamp_ns), frame_id=WORLD, id="background",
                                                 triangles=[tri])])


def places_update(view: SceneView, stamp_ns: int) -> Any:
    m = _m()
    spheres = [m.SpherePrimitive(pose=_pose(p), size=m.Vector3(x=0.08, y=0.08, z=0.08), color=_color(c))
               for p, c in zip(view.place_xyz, view.place_rgb, strict=True)]
    edges = m.LinePrimitive(type=m.LinePrimitiveLineType.LineList, pose=_pose((0, 0, 0)), thickness=0.01,
                            points=[_point(p) for p in view.edges_xyz.reshape(-1, 3)],
                            color=_color((150, 150, 150)))
    return m.SceneUpdate(entities=[
        m.SceneEntity(timestamp=stamp(stamp_ns), frame_id=WORLD, id="places", spheres=spheres),
        m.SceneEntity(timestamp=stamp(stamp_ns), frame_id=WORLD, id="place_edges", lines=[edges])])


def regions_update(view: SceneView, stamp_ns: int) -> Any:
    m = _m()
    entities = []
    for r in view.regions:
        entities.append(m.SceneEntity(
            timestamp=stamp(stamp_ns), frame_id=WORLD, id=f"region/{r.id}",
            spheres=[m.SpherePrimitive(pose=_pose(r.center_xyz), size=m.Vector3(x=0.25, y=0.25, z=0.25),
                                       color=_color(r.color_rgb, 0.8))],
            texts=[m.TextPrimitive(pose=_pose(np.asarray(r.center_xyz) + 0.3 * view.up_world), billboard=True,
                                   font_size=18.0, scale_invariant=True, color=_color(r.color_rgb), text=r.name)],
            metadata=[m.KeyValuePair(key="place_ids", value=",".join(map(str, r.place_ids)))]))
    return m.SceneUpdate(entities=entities)


def trajectory_update(xyz: np.ndarray, stamp_ns: int) -> Any:
    m = _m()
    line = m.LinePrimitive(type=m.LinePrimitiveLineType.LineStrip, pose=_pose((0, 0, 0)), thickness=0.015,
                           points=[_point(p) for p in xyz], color=_color((214, 39, 40)))
    return m.SceneUpdate(entities=[m.SceneEntity(timestamp=stamp(stamp_ns), frame_id=WORLD, id="trajectory",
                                                 lines=[line])])


def camera_transform(T_world_cam: np.ndarray, stamp_ns: int) -> Any:
    m = _m()
    x, y, z = (float(v) for v in T_world_cam[:3, 3])
    qw, qx, qy, qz = (float(v) for v in matrix_to_quat_wxyz(T_world_cam[:3, :3]))
    return m.FrameTransform(timestamp=stamp(stamp_ns), parent_frame_id=WORLD, child_frame_id=CAMERA,
                            translation=m.Vector3(x=x, y=y, z=z), rotation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))


def calibration(view: SceneView, stamp_ns: int) -> Any | None:
    k = view.intrinsics
    if k is None:
        return None
    return _m().CameraCalibration(
        timestamp=stamp(stamp_ns), frame_id=CAMERA, width=int(k.width), height=int(k.height),
        distortion_model="plumb_bob", D=[float(d) for d in (k.distortion or (0.0,) * 5)],
        K=[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0], R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        P=[k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0])


# -- the scene as a time-ordered message stream -----------------------------------------------

def object_messages(o: ObjectView, origin_ns: int, up_world: np.ndarray) -> Iterator[tuple[int, Any]]:
    """(log time ns, SceneUpdate) for one object: added at each interval's start, moved, deleted at its end."""
    m = _m()

    def ns(t: float) -> int:
        return origin_ns + int(round(t * 1e9))

    for start, end in o.intervals_s:
        for t, xyz in o.shown(start, end):
            yield ns(t), m.SceneUpdate(entities=[object_entity(o, xyz, ns(t), up_world)])
        yield ns(end), m.SceneUpdate(deletions=[delete_entity(f"object/{o.id}", ns(end) + 1)])


def log_scene(channels: Channels, view: SceneView) -> None:
    """Every message of the scene, in log-time order."""
    origin = int(view.time_origin_ns)
    t0 = origin + int(round(view.span_s[0] * 1e9))
    first: list[tuple[int, int, Any, Any]] = []  # (time, order, channel, message)
    mesh = mesh_update(view, t0)
    if mesh is not None:
        first.append((t0, 0, channels.scene["mesh"], mesh))
    first.append((t0, 1, channels.scene["places"], places_update(view, t0)))
    first.append((t0, 2, channels.scene["regions"], regions_update(view, t0)))
    if len(view.T_world_cam) > 1:
        first.append((t0, 3, channels.scene["trajectory"], trajectory_update(view.T_world_cam[:, :3, 3], t0)))
    cal = calibration(view, t0)
    if cal is not None:
        first.append((t0, 4, channels.calibration, cal))
    events: list[tuple[int, int, Any, Any]] = []
    for o in view.objects:
        events += [(t, 5, channels.scene["objects"], msg) for t, msg in object_messages(o, origin, view.up_world)]
    for t_s, T in zip(view.camera_t_s, view.T_world_cam, strict=True):
        t = origin + int(round(float(t_s) * 1e9))
        events.append((t, 6, channels.tf, camera_transform(T, t)))
    m = _m()
    for im in view.images:
        t = origin + int(round(im.t_s * 1e9))
        events.append((t, 7, channels.image, m.CompressedImage(timestamp=stamp(t), frame_id=CAMERA, data=im.jpeg,
                                                               format="jpeg")))
    events.sort(key=lambda e: (e[0], e[1]))
    for t, _, channel, msg in first + events:
        channel.log(msg, log_time=max(int(t), 0))


def write_mcap(view: SceneView, path: Path) -> None:
    fg = import_foxglove()
    context = fg.Context()
    with atomic_path(path) as tmp:
        writer = fg.open_mcap(str(tmp), allow_overwrite=True, context=context)
        try:
            log_scene(Channels(context), view)
        finally:
            writer.close()
