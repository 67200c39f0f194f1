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


def background_points(run: RunDir, max_points: int = 200_000) -> np.ndarray | None:
    path = run / layout.MAP_BACKGROUND_MESH
    if not path.is_file():
        return None
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    pts = np.asarray(mesh.vertices)
    if len(pts) > max_points:
        pts = pts[:: len(pts) // max_points + 1]
    return pts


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
    rec = run.require_stage("cluster")
    chosen = list(dict.fromkeys(formats or cfg.export.formats))
    unknown = [f for f in chosen if f not in fmt.FORMATS]
    if unknown:
        raise ConfigError(f"unknown export format(s) {', '.join(unknown)}; choose from {', '.join(fmt.FORMATS)}")
    check_viewer_extras(chosen)
    outputs = [f"{layout.EXPORT_DIR}/{fmt.FILENAMES[f]}" for f in chosen]
    needs_scene = bool(set(chosen) & set(fmt.VIEWER_FORMATS))
    viewer = [cfg.export.rrd_images_every, cfg.export.viewer_max_triangles] if needs_scene else []
    fingerprint = fingerprint_of("export", chosen, cfg.export.json_features, *viewer, rec.get("fingerprint"))

    def body() -> dict[str, Any]:
        graph = load_scene_graph(run.path)
        written = {}
        extra: dict[str, Any] = {}
        scene = None
        if needs_scene:
            from daaam_cli.export.scene import build_scene

            scene = build_scene(run.path, graph, cfg.export.rrd_images_every, cfg.export.viewer_max_triangles)
        for f in chosen:
            dest = run / f"{layout.EXPORT_DIR}/{fmt.FILENAMES[f]}"
            if f == "render":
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
        return {"files": written, "objects": len(graph.objects), "places": len(graph.places),
                "regions": len(graph.regions), **extra}

    return run.run_stage("export", fingerprint, outputs, body, force=force)
