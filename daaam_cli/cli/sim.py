"""The ``daaam sim`` command: synthetic recordings with ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from daaam_cli.cli.options import GlobalOptions, command

sim_app = typer.Typer()


@sim_app.command(rich_help_panel="Data")
@command
def sim(
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (recording.mcap, ground_truth.json, questions.json).")],
    seed: Annotated[Optional[int], typer.Option("--seed", help="Seed of everything random (sim.seed).")] = None,
    duration: Annotated[Optional[float], typer.Option("--duration", help="Recording length, seconds.")] = None,
    rate: Annotated[Optional[float], typer.Option("--rate", help="Frame rate, Hz.")] = None,
    width: Annotated[Optional[int], typer.Option("--width", help="Image width, pixels.")] = None,
    height: Annotated[Optional[int], typer.Option("--height", help="Image height, pixels.")] = None,
    preset: Annotated[Optional[str], typer.Option("--preset", help="configs/sim_NAME.yaml: small, apartment, long, replica.")] = None,
    mesh: Annotated[Optional[Path], typer.Option("--mesh", help="Render this mesh (vertex colours) instead of a procedural scene.")] = None,
    trajectory: Annotated[Optional[Path], typer.Option("--trajectory", help="With --mesh: camera-to-world poses, 16 numbers a line (Replica traj.txt).")] = None,
    max_frames: Annotated[Optional[int], typer.Option("--max-frames", help="Stop after N frames (a quick recording).")] = None,
    *,
    opts: GlobalOptions,
) -> None:
    """Render a synthetic RGB-D recording (ROS 2 MCAP) with full ground truth and questions."""
    import json

    from daaam_cli.cli.console import console, track
    from daaam_cli.configuration import load_config
    from daaam_cli.sim.stage import load_preset, run_sim, summary_lines

    flags = {"seed": seed, "duration_s": duration, "rate_hz": rate, "width": width, "height": height,
             "mesh_path": mesh, "trajectory_path": trajectory, "max_frames": max_frames}
    # paths as JSON strings (valid YAML), so that a name like "yes" or "1.0" stays a string
    overrides = [f"sim.{k}={json.dumps(str(v)) if isinstance(v, Path) else v}" for k, v in flags.items()
                 if v is not None] + opts.set
    base = load_preset(preset) if preset else None
    cfg = load_config(opts.config, overrides, base=base)
    outcome = run_sim(Path(out), cfg, force=opts.force, progress=track)
    for line in summary_lines(outcome):
        console.print(line, soft_wrap=True)
