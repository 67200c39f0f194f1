"""Wiring of the ingest stage: source → per-frame checks → ``frames.parquet`` + summary."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from daaam_cli.artifacts import frames as frames_artifact
from daaam_cli.artifacts import layout
from daaam_cli.artifacts.atomic import write_json_atomic
from daaam_cli.artifacts.run_dir import RunDir, StageOutcome, file_fingerprint, fingerprint_of
from daaam_cli.configuration import config_hash, to_dict
from daaam_cli.errors import InputError


class StampChecker:
    """Per-frame step: refuse non-monotonic stamps (a sign of a broken recording)."""

    def __init__(self, source_path: Path):
        self.source_path = source_path
        self.last_ns: int | None = None

    def __call__(self, frame: frames_artifact.EncodedFrame) -> None:
        if self.last_ns is not None and frame.stamp_ns <= self.last_ns:
            raise InputError(
                f"'{self.source_path}': frame stamps are not increasing "
                f"({frame.stamp_ns} ns after {self.last_ns} ns); the recording's time stamps are broken"
            )
        self.last_ns = frame.stamp_ns


def run_ingest(src: Path, out: Path, cfg: Any, force: bool = False) -> StageOutcome:
    """Ingest ``src`` into the run directory ``out``."""
    from daaam_cli.sources.base import open_source

    src = Path(src)
    if not src.exists():
        raise InputError(f"input '{src}' does not exist")
    run = RunDir(out)
    section_hash = config_hash(cfg.ingest)
    source_fp = file_fingerprint(src)
    fingerprint = fingerprint_of("ingest", section_hash, source_fp)

    def body() -> dict[str, Any]:
        source = open_source(src, cfg.ingest)
        check = StampChecker(src)
        info = source.info
        extra = {
            "source": str(src.resolve()),
            "source_format": info.format,
            "streams": info.streams,
            "world_frame": info.world_frame,
            "camera_frame": info.camera_frame,
            "up_world": info.up_world,
        }
        first_ns = last_ns = None
        kept = 0
        seen = 0
        size = None
        with frames_artifact.FramesWriter(run / layout.FRAMES, section_hash, extra,
                                          cfg.ingest.row_group_frames) as writer:
            for frame in source.frames():
                check(frame)
                seen += 1
                if (seen - 1) % max(1, cfg.ingest.stride):
                    continue
                writer.add(frame)
                kept += 1
                size = (frame.intrinsics.width, frame.intrinsics.height)
                first_ns = frame.stamp_ns if first_ns is None else first_ns
                last_ns = frame.stamp_ns
                if cfg.ingest.max_frames is not None and kept >= cfg.ingest.max_frames:
                    break
            if kept == 0:
                st = source.stats
                raise InputError(
                    f"'{src}': no synchronised frames with poses "
                    f"({st.candidate_frames} candidates, {st.dropped_no_pair} without a colour/depth partner, "
                    f"{st.dropped_no_pose} without a pose within {cfg.ingest.pose_tolerance_s} s)"
                )
        duration_s = (last_ns - first_ns) / 1e9 if kept > 1 else 0.0
        st = source.stats
        summary = {
            "source": str(src),
            "format": info.format,
            "streams": info.streams,
            "world_frame": info.world_frame,
            "camera_frame": info.camera_frame,
            "up_world": info.up_world,
            "frames": kept,
            "first_stamp_ns": first_ns,
            "duration_s": round(duration_s, 3),
            "rate_hz": round((kept - 1) / duration_s, 3) if duration_s > 0 else None,
            "image_size": size,
            "candidates": st.candidate_frames,
            "dropped_no_pair": st.dropped_no_pair,
            "dropped_no_pose": st.dropped_no_pose,
            "dropped_other": st.dropped_other,
            "notes": st.notes,
        }
        write_json_atomic(run / layout.INGEST_SUMMARY, summary)
        return summary

    cfg_dict = to_dict(cfg)
    outcome = run.run_stage("ingest", fingerprint, [layout.FRAMES, layout.INGEST_SUMMARY], body, force=force,
                            inputs={"source": source_fp})
    run.write_resolved_config(cfg_dict, config_hash(cfg))
    return outcome


def print_summary(outcome: StageOutcome, out: Path) -> None:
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
    table.add_row("world up", str(s.get("up_world") or "unknown"))
    if s.get("world_frame") or s.get("camera_frame"):
        table.add_row("frames (tf)", f"{s.get('world_frame')} → {s.get('camera_frame')}")
    for note in s.get("notes") or []:
        table.add_row("note", note)
    if not outcome.skipped:
        table.add_row("time", f"{outcome.seconds:.2f} s")
    console.print(table)
