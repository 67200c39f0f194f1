"""Human-readable summaries of stage results (rich tables on stdout)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from daaam_cli.artifacts import layout
from daaam_cli.artifacts.run_dir import StageOutcome


def _vec(v: object) -> str:
    return "[" + ", ".join(f"{x:.3f}" for x in v) + "]"  # type: ignore[attr-defined]


def _open_table(stage: str, outcome: StageOutcome, run: Path, target: Path) -> Any:
    """Say when a stage was skipped; the result table titled with where it wrote."""
    from rich.table import Table

    from daaam_cli.cli.console import out as console

    if outcome.skipped:
        console.print(f"{stage}: up to date in {run} (use --force to rerun)")
    return Table(title=f"{stage} → {target}", show_header=False)


def _close_table(table: Any, outcome: StageOutcome) -> None:
    from daaam_cli.cli.console import out as console

    if not outcome.skipped:
        peak = f", peak memory {outcome.peak_rss_mb:.0f} MB" if outcome.peak_rss_mb else ""
        table.add_row("time", f"{outcome.seconds:.1f} s{peak}")
    console.print(table)


def print_ingest_summary(outcome: StageOutcome, out: Path) -> None:
    s = outcome.result
    table = _open_table("ingest", outcome, out, out / layout.FRAMES)
    table.add_row("source", f"{s.get('source')} ({s.get('format')})")
    for role, stream in (s.get("streams") or {}).items():
        table.add_row(f"  {role}", str(stream))
    table.add_row("frames", str(s.get("frames")))
    table.add_row("duration", f"{s.get('duration_s')} s")
    table.add_row("rate", f"{s.get('rate_hz')} Hz")
    size = s.get("image_size")
    if size:
        table.add_row("image size", f"{size[0]}×{size[1]}")
    table.add_row("dropped", f"{s.get('dropped_no_pair')} unpaired, {s.get('dropped_no_pose')} without pose, "
                  f"{s.get('dropped_other')} other (of {s.get('candidates')} candidates)")
    poses = s.get("poses") or {}
    if poses.get("source") == "estimated":
        table.add_row("poses", f"estimated (RGB-D odometry, {poses.get('loop_closures')} loop closures): "
                      f"{poses.get('frames_tracked')} tracked, {poses.get('frames_flagged')} flagged, "
                      f"{poses.get('keyframes')} keyframes, {poses.get('ms_per_frame')} ms per frame; "
                      f"up from {poses.get('up_from')}")
    up = s.get("up_world")
    table.add_row("world up", _vec(up) if up else "unknown (estimated by map)")
    if s.get("platform") and s["platform"] != "unknown":
        table.add_row("platform", f"{s['platform']} camera (sets the places footprint: map.places.platform)")
    if s.get("world_frame") or s.get("camera_frame"):
        table.add_row("frames (tf)", f"{s.get('world_frame')} → {s.get('camera_frame')}")
    for note in s.get("notes") or []:
        table.add_row("note", note)
    _close_table(table, outcome)


def print_map_summary(outcome: StageOutcome, run: Path) -> None:
    s = outcome.result
    table = _open_table("map", outcome, run, run / "map")
    table.add_row("frames", str(s.get("frames")))
    table.add_row("observations", f"{s.get('observations')} in {s.get('tracks')} tracks")
    rejected = f"; {s['dynamic_rejected']} rejected by the motion check" if s.get("dynamic_rejected") else ""
    table.add_row("fragments", f"{s.get('fragments')} ({s.get('dynamic_fragments')} dynamic{rejected})")
    table.add_row("background", f"{s.get('background_vertices')} vertices, {s.get('background_triangles')} triangles")
    table.add_row("up / floor", f"{_vec(s.get('up_world') or [])} ({s.get('up_source')}), floor at "
                  f"{s.get('floor_height_m'):.3f} m" if s.get("floor_found") else f"floor not found: {s.get('note')}")
    corridor = f" ({s['corridor_edges']} through corridors)" if s.get("corridor_edges") else ""
    table.add_row("places", f"{s.get('places')} places, {s.get('place_edges')} edges{corridor}")
    det = s.get("detector") or {}
    if det.get("ran"):
        table.add_row("detector", f"{det.get('model')} on {det.get('frames')} frames: {det.get('split', 0)} segments "
                      f"split, {det.get('carved', 0)} carved, {det.get('seeded', 0)} seeded, {det.get('class_votes', 0)} class votes")
    elif det:
        table.add_row("detector", f"not run: {det.get('reason')}")
    if s.get("platform"):
        table.add_row("footprint", f"{s['platform']}, radius {s.get('footprint_radius_m', 0):.2f} m "
                      "(map.places.platform)")
    for name, t in (s.get("timings") or {}).items():
        if t.get("count") == 1:
            table.add_row(f"  {name}", f"{t['total_s'] * 1e3:.0f} ms once")
        else:
            table.add_row(f"  {name}", f"{t['median_ms']:.1f} ms/frame median, {t['total_s']:.1f} s total")
    if s.get("debug_images"):
        table.add_row("debug images", str(run / "map" / "debug"))
    _close_table(table, outcome)


def print_describe_summary(outcome: StageOutcome, run: Path) -> None:
    s = outcome.result
    table = _open_table("describe", outcome, run, run / "describe")
    table.add_row("windows", str(s.get("windows")))
    table.add_row("frames selected", f"{s.get('selected_frames')} of {s.get('frames_with_observations')} "
                  "frames with fragments")
    sel = s.get("selection") or {}
    table.add_row("selection", f"{sel.get('median_time_ms')} ms median per window, max gap {sel.get('max_gap'):.2g}, "
                  f"{', '.join(sel.get('statuses', []))}")
    table.add_row("descriptions", f"{s.get('descriptions')} for {s.get('fragments_described')} of "
                  f"{s.get('fragments')} fragments ({s.get('describer')})")
    table.add_row("places", f"{s.get('places_described')} of {s.get('places')} described")
    det = s.get("detector") or {}
    table.add_row("classes", f"{s.get('fragments_with_class', 0)} described fragments with a class, from "
                  f"{det.get('model')} on {s.get('detected_frames', 0)} selected frames" if det.get("ran")
                  else f"none: {det.get('reason', 'no detector')}")
    fm = s.get("feature_models") or {}
    table.add_row("features", f"{fm.get('text_model')} ({fm.get('text_dim')}-d)"
                  + (f" + {fm.get('image_model')} ({fm.get('image_dim')}-d)" if fm.get("image_dim") else ""))
    _close_table(table, outcome)


def _flat(result: dict, prefix: str = "") -> list[tuple[str, str]]:
    rows = []
    for key, value in result.items():
        if isinstance(value, dict) and len(value) <= 12:
            rows.extend(_flat(value, f"{prefix}{key}."))
        elif isinstance(value, (list, tuple)) and len(value) > 6:
            rows.append((prefix + key, f"{len(value)} items"))
        else:
            rows.append((prefix + key, str(value)))
    return rows


def print_stage_result(stage: str, outcome: StageOutcome, run: Path) -> None:
    """A generic two-column table of a stage's result."""
    table = _open_table(stage, outcome, run, run / stage)
    for key, value in _flat(outcome.result):
        table.add_row(key, value)
    _close_table(table, outcome)


def _estimated_poses(ingest: dict[str, Any]) -> str:
    poses = ingest.get("poses") or {}
    if poses.get("source") != "estimated":
        return ""
    flagged = f", {poses['frames_flagged']} frames flagged" if poses.get("frames_flagged") else ""
    return f"; poses: estimated (RGB-D odometry, {poses.get('loop_closures')} loop closures){flagged}"


class PipelineProgress:
    """Per-stage progress of `daaam run`: a spinner while a stage runs, a line when it ends."""

    def __init__(self, run: Path, final: bool = True):
        self.run = run
        self.final = final  # the whole pipeline: say where the scene graph is at the end
        self._status = None

    def __enter__(self) -> PipelineProgress:
        return self

    def update(self, stage: str, event: str, outcome: StageOutcome | None) -> None:
        from daaam_cli.cli.console import console

        if event == "start":
            self._status = console.status(f"[bold]{stage}[/] running …")
            self._status.__enter__()
            return
        if self._status is not None:
            self._status.__exit__(None, None, None)
            self._status = None
        assert outcome is not None
        r = outcome.result
        detail = {
            "ingest": lambda: f"{r.get('frames')} frames, {r.get('duration_s')} s at {r.get('rate_hz')} Hz"
                              + _estimated_poses(r) + (", mapped as they came" if r.get("map_alongside") else ""),
            "map": lambda: f"{r.get('fragments')} fragments, {r.get('places')} places, {r.get('background_triangles')} "
                           "background triangles" + (" (alongside ingest)" if r.get("mapped_while_ingesting") else ""),
            "describe": lambda: f"{r.get('descriptions')} descriptions of {r.get('fragments_described')} fragments in "
                                f"{r.get('windows')} windows",
            "optimize": lambda: f"{r.get('objects')} objects from {r.get('fragments')} fragments"
                                + (f", {r['objects_with_class']} with a class" if r.get("objects_with_class") else ""),
            "cluster": lambda: f"{r.get('regions')} regions, {r.get('places')} places, {r.get('visits')} visits",
            "export": lambda: ", ".join(str(v) for v in (r.get("files") or {}).values()),
        }.get(stage, lambda: "")()
        state = "up to date" if outcome.skipped else f"{outcome.seconds:.1f} s"
        peak = f"  [dim]{outcome.peak_rss_mb:.0f} MB peak[/]" if outcome.peak_rss_mb and not outcome.skipped else ""
        console.print(f"[green]✓[/] [bold]{stage:<9}[/] {state:>10}  {detail}{peak}", highlight=False)

    def __exit__(self, *exc: object) -> None:
        from daaam_cli.cli.console import console, out

        if self._status is not None:
            self._status.__exit__(None, None, None)
        if exc[0] is None and self.final:
            out.print(f"\nScene graph: {self.run / 'export'}  (query it: daaam search {self.run} \"red chair\")")
            if exc[0] is None:
                console.print("", end="")


def print_realtime_summary(summary: dict, run: Path) -> None:
    from rich.table import Table

    from daaam_cli.cli.console import out as console

    r = summary["realtime"]
    table = Table(title=f"realtime → {run}", show_header=False)
    table.add_row("frames", f"{r['frames_in']} in at {r['replay_rate_hz']} Hz (recorded at {r['sensor_rate_hz']} Hz), "
                  f"{r['frames_mapped']} mapped, "
                  f"{r['frames_dropped']} dropped")
    table.add_row("time", f"{r['recording_s']} s of recording in {r['wall_s']} s (realtime factor "
                  f"{r['realtime_factor']})")
    table.add_row("map", f"{r['map_ms_per_frame_median']} ms/frame median, p95 {r['map_ms_per_frame_p95']} ms")
    table.add_row("describe", f"{r['windows']} windows, latency {r['window_latency_s_median']} s median, "
                  f"{r['window_latency_s_max']} s max")
    stages = summary.get("stages", {})
    if "cluster" in stages:
        c = stages["cluster"]
        table.add_row("scene graph", f"{c.get('objects')} objects, {c.get('places')} places, {c.get('regions')} "
                      f"regions → {run / 'export'}")
    console.print(table)
