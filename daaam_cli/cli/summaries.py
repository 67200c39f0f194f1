"""Human-readable summaries of stage results (rich tables on stdout)."""

from __future__ import annotations

from pathlib import Path

from daaam_cli.artifacts import layout
from daaam_cli.artifacts.run_dir import StageOutcome


def print_ingest_summary(outcome: StageOutcome, out: Path) -> None:
    from rich.table import Table

    from daaam_cli.cli.console import out as console

    s = outcome.result
    if outcome.skipped:
        console.print(f"ingest: up to date in {out} (use --force to rerun)")
    table = Table(title=f"ingest → {out / layout.FRAMES}", show_header=False)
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
    up = s.get("up_world")
    table.add_row("world up", "[" + ", ".join(f"{v:.3f}" for v in up) + "]" if up else "unknown (estimated by map)")
    if s.get("world_frame") or s.get("camera_frame"):
        table.add_row("frames (tf)", f"{s.get('world_frame')} → {s.get('camera_frame')}")
    for note in s.get("notes") or []:
        table.add_row("note", note)
    if not outcome.skipped:
        table.add_row("time", f"{outcome.seconds:.2f} s")
    console.print(table)
