"""Wiring of the export stage: the run's scene graph → files people open, in RUN/export/."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from daaam_cli.artifacts import layout
from daaam_cli.artifacts.run_dir import RunDir, StageOutcome, fingerprint_of
from daaam_cli.artifacts.scene_graph_io import load_scene_graph
from daaam_cli.errors import ConfigError
from daaam_cli.export import formats as fmt


def background_points(run: RunDir, max_points: int = 200_000, with_colours: bool = False) -> Any:
    """The background mesh's vertices (every k-th, at most ``max_points``), or None without a mesh;
    with ``with_colours``: (points, colours in [0, 1] or None), (None, None) without a mesh."""
    path = run / layout.MAP_BACKGROUND_MESH
    if not path.is_file():
        return (None, None) if with_colours else None
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    pts = np.asarray(mesh.vertices)
    cols = np.asarray(mesh.vertex_colors) if mesh.has_vertex_colors() else None
    if len(pts) > max_points:
        step = len(pts) // max_points + 1
        pts = pts[::step]
        cols = None if cols is None else cols[::step]
    return (pts, cols) if with_colours else pts


def check_viewer_extras(formats: list[str]) -> None:
    """Fail before any work when a viewer format's optional package is missing (one line: the extra)."""
    if "rrd" in formats:
        from daaam_cli.export.rerun_rrd import import_rerun

        import_rerun()
    if "mcap" in formats:
        from daaam_cli.export.foxglove_mcap import import_foxglove

        import_foxglove()


def run_export(run_path: Path, cfg: Any, formats: list[str] | None = None, force: bool = False) -> StageOutcome:
    run = RunDir(run_path)
    chosen = list(dict.fromkeys(formats or cfg.export.formats))
    unknown = [f for f in chosen if f not in fmt.FORMATS]
    if unknown:
        raise ConfigError(f"unknown export format(s) {', '.join(unknown)}; choose from {', '.join(fmt.FORMATS)}")
    frames_only = set(chosen) <= set(fmt.FRAME_FORMATS)
    rec = run.require_stage("ingest" if frames_only else "cluster")
    check_viewer_extras(chosen)
    outputs = [f"{layout.EXPORT_DIR}/{fmt.FILENAMES[f]}" for f in chosen]
    needs_scene = bool(set(chosen) & set(fmt.VIEWER_FORMATS))
    viewer = [cfg.export.rrd_images_every, cfg.export.viewer_max_triangles] if needs_scene else []
    colmap = [cfg.export.colmap_every, cfg.export.colmap_images] if "colmap" in chosen else []
    fingerprint = fingerprint_of("export", chosen, cfg.export.json_features, *viewer, *colmap, rec.get("fingerprint"))

    def body() -> dict[str, Any]:
        graph = None if frames_only else load_scene_graph(run.path)
        written = {}
        extra: dict[str, Any] = {}
        scene = None
        if needs_scene:
            from daaam_cli.export.scene import build_scene

            scene = build_scene(run.path, graph, cfg.export.rrd_images_every, cfg.export.viewer_max_triangles)
        for f in chosen:
            dest = run / f"{layout.EXPORT_DIR}/{fmt.FILENAMES[f]}"
            if f == "colmap":
                from daaam_cli.export.colmap import write_colmap

                pts, colours = background_points(run, with_colours=True)
                extra["colmap"] = write_colmap(run.path, dest, cfg.export.colmap_every, cfg.export.colmap_images,
                                               pts, colours)
            elif f == "render":
                from daaam_cli.export.render import write_render

                write_render(scene, dest)
            elif f == "rrd":
                from daaam_cli.export.rerun_rrd import write_rrd

                write_rrd(scene, dest, name=run.path.name)
            elif f == "mcap":
                from daaam_cli.export.foxglove_mcap import write_mcap

                write_mcap(scene, dest)
            elif f == "json":
                fmt.write_json(graph, dest, with_features=cfg.export.json_features)
            elif f == "png":
                drawn = fmt.write_png(graph, dest, background_xyz=background_points(run))
                extra["png_labels"] = f"{len(drawn['labels'])} placed, {drawn['skipped']} left out (no free spot)"
            else:
                fmt.WRITERS[f](graph, dest)
            written[f] = str(dest)
        counts = {} if graph is None else {"objects": len(graph.objects), "places": len(graph.places),
                                           "regions": len(graph.regions)}
        return {"files": written, **counts, **extra}

    return run.run_stage("export", fingerprint, outputs, body, force=force)
