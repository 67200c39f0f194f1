"""The scene as a Rerun recording (``scene_graph.rrd``), on the recording's own timeline.

Entity paths (all in the world frame, metres; timeline ``time`` in seconds from the start):

* ``world/mesh`` — the background mesh (static);
* ``world/objects/<id>`` — the object's box and label while it is observed (cleared in between);
  dynamic objects move along their trajectory; ``description``/``class_name`` ride along as values;
* ``world/places`` and ``world/places/edges`` — places coloured by region, traversable edges;
* ``world/regions`` — one labelled point per region;
* ``world/trajectory`` — the camera's path; ``world/camera`` its pose over time, with
  ``world/camera/image`` the pinhole (a frustum in the viewer) and, with images, the colour frame
  and ``world/camera/image/objects`` the objects' masks.

Opening it is ``rerun RUN/export/scene_graph.rrd``. Needs the ``rerun`` extra.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts.atomic import atomic_path
from daaam_cli.errors import ConfigError
from daaam_cli.export.scene import ObjectView, SceneView

TIMELINE = "time"
APPLICATION_ID = "daaam"


def import_rerun() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise ConfigError("the Rerun export and view need rerun-sdk: pip install 'daaam[rerun]'") from None
    return rr


def _view_coordinates(rr: Any, up: np.ndarray) -> Any | None:
    """Rerun's world axes when up is along one of them (else the viewer's default)."""
    axis = int(np.argmax(np.abs(up)))
    if abs(up[axis]) < 0.99:
        return None
    name = f"RIGHT_HAND_{'XYZ'[axis]}_{'UP' if up[axis] > 0 else 'DOWN'}"
    return getattr(rr.ViewCoordinates, name)


def log_static(rec: Any, view: SceneView) -> None:
    """What does not change over time: world axes, mesh, places, edges, regions, trajectory, pinhole."""
    rr = import_rerun()
    coords = _view_coordinates(rr, view.up_world)
    if coords is not None:
        rec.log("world", coords, static=True)
    if view.mesh_xyz is not None:
        rec.log("world/mesh", rr.Mesh3D(vertex_positions=view.mesh_xyz.astype(np.float32),
                                        triangle_indices=view.mesh_triangles.astype(np.uint32),
                                        vertex_colors=view.mesh_rgb), static=True)
    if len(view.place_xyz):
        rec.log("world/places", rr.Points3D(view.place_xyz, colors=view.place_rgb, radii=0.04), static=True)
    if len(view.edges_xyz):
        rec.log("world/places/edges", rr.LineStrips3D(view.edges_xyz, colors=[150, 150, 150], radii=0.01),
                static=True)
    if view.regions:
        rec.log("world/regions", rr.Points3D([r.center_xyz for r in view.regions],
                                             colors=[r.color_rgb for r in view.regions], radii=0.12,
                                             labels=[r.name for r in view.regions], show_labels=True), static=True)
    if len(view.T_world_cam) > 1:
        rec.log("world/trajectory", rr.LineStrips3D([view.T_world_cam[:, :3, 3]], colors=[214, 39, 40], radii=0.01),
                static=True)
    if view.intrinsics is not None:
        k = view.intrinsics
        rec.log("world/camera/image", rr.Pinhole(focal_length=[k.fx, k.fy], principal_point=[k.cx, k.cy],
                                                 resolution=[k.width, k.height], camera_xyz=rr.ViewCoordinates.RDF,
                                                 image_plane_distance=0.3), static=True)
    for o in view.objects:
        rec.log(f"world/objects/{o.id}", rr.AnyValues(description=o.description, class_name=o.class_name or ""),
                static=True)
    if view.images:
        rec.log("world/camera/image/objects", rr.AnnotationContext(
            [(o.id + 1, o.label, tuple(int(c) for c in o.color_rgb)) for o in view.objects]), static=True)


def log_camera(rec: Any, t_s: np.ndarray, T_world_cam: np.ndarray) -> None:
    """The camera's pose at every time, as columns (cheap for long recordings)."""
    rr = import_rerun()
    if not len(t_s):
        return
    rec.send_columns("world/camera", indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, np.float64))],
                     columns=rr.Transform3D.columns(translation=T_world_cam[:, :3, 3],
                                                    mat3x3=T_world_cam[:, :3, :3]))


def box(rr: Any, o: ObjectView, center: np.ndarray) -> Any:
    return rr.Boxes3D(centers=[center], half_sizes=[o.half_size_xyz], labels=[o.label], colors=[o.color_rgb],
                      show_labels=True)


def log_object(rec: Any, o: ObjectView) -> None:
    """The object's box while it is observed: shown at each interval's start, cleared at its end."""
    rr = import_rerun()
    path = f"world/objects/{o.id}"
    for start, end in o.intervals_s:
        for t, center in o.shown(start, end):
            rec.set_time(TIMELINE, duration=t)
            rec.log(path, box(rr, o, center))
        rec.set_time(TIMELINE, duration=end + 1e-6)  # just after its last sighting (which stays visible)
        rec.log(path, rr.Clear(recursive=False))
    if o.dynamic and len(o.path_xyz) > 1:
        rec.log(f"{path}/path", rr.LineStrips3D([o.path_xyz], colors=[o.color_rgb], radii=0.01), static=True)


def log_images(rec: Any, view: SceneView) -> None:
    rr = import_rerun()
    for im in view.images:
        rec.set_time(TIMELINE, duration=im.t_s)
        rec.log("world/camera/image", rr.EncodedImage(contents=im.jpeg, media_type="image/jpeg"))
        rec.log("world/camera/image/objects", rr.SegmentationImage(im.object_ids))


def log_scene(rec: Any, view: SceneView) -> None:
    log_static(rec, view)
    log_camera(rec, view.camera_t_s, view.T_world_cam)
    for o in view.objects:
        log_object(rec, o)
    log_images(rec, view)


def new_recording(name: str) -> Any:
    rr = import_rerun()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=name)
    rec.set_log_time_enabled(False)  # the recording's own timeline is the one that means something
    rec.set_log_tick_enabled(False)
    return rec


def write_rrd(view: SceneView, path: Path, name: str = "daaam") -> None:
    rec = new_recording(name)
    with atomic_path(path) as tmp:
        rec.save(str(tmp))
        rec.send_recording_name(name)
        log_scene(rec, view)
        rec.flush()
        rec.disconnect()
