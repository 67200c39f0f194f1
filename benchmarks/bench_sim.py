"""Simulator throughput at 640x480: rendered frames/s, against one raw ray cast of the same scene.

Builds the world of a preset (default ``apartment``: four rooms, ~45 objects) and times, in the
same process and on the same camera poses along the robot's tour:

- cast (baseline): one ``RaycastingScene.cast_rays`` call on the frame's prepared rays, nothing else;
- render: :meth:`World.render` (rays, cast, shading, z-depth, instance ids, the person);
- render + write: render, sensor noise, visibility counts and the MCAP frame (zstd), as ``daaam sim`` does.

Prints frames/s for each and the ratios to the baseline. Usage:
``python benchmarks/bench_sim.py [N_FRAMES] [--preset NAME]``. The machine is shared and ray
casting uses every core, so absolute numbers move with the load; the ratios move less.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(n: int = 60, preset: str = "apartment") -> int:
    import numpy as np
    import open3d as o3d

    from daaam_cli.configuration import load_config
    from daaam_cli.sim.ground_truth import VisibilityTracker
    from daaam_cli.sim.render import make_rays
    from daaam_cli.sim.stage import load_preset, stamp_ns
    from daaam_cli.sim.world import build_world, static_transforms
    from daaam_cli.sim.writer import RecordingWriter

    cfg = load_config(None, ["sim.width=640", "sim.height=480"], base=load_preset(preset))
    sim = cfg.sim
    t0 = time.perf_counter()
    world = build_world(sim)
    t_build = time.perf_counter() - t0
    frames = np.linspace(0, len(world.frame_times) - 1, n).round().astype(int).tolist()
    for i in frames[:3]:  # warm: scene build, first casts
        world.render(i)

    def best_of(fn, repeats: int = 3) -> float:
        best = float("inf")
        for _ in range(repeats):
            t = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t)
        return best

    def cast_only() -> None:
        for i in frames:
            geo = world.static_geometry(world.frame_times[i])
            rays = o3d.core.Tensor.from_numpy(make_rays(world.T_world_cam(i), world.dirs_cam))
            t = time.perf_counter()
            geo.scene.cast_rays(rays)
            cast_times.append(time.perf_counter() - t)

    def render_only() -> None:
        for i in frames:
            world.render(i)

    def render_write() -> None:
        with tempfile.TemporaryDirectory(prefix="daaam-bench-sim-") as tmp:
            vis = VisibilityTracker(world.max_id, sim.visibility_min_pixels)
            with RecordingWriter(Path(tmp) / "bench.mcap", world.intrinsics, sim.compression) as rec:
                rec.write_static_transforms(sim.time_origin_ns, static_transforms(sim))
                for i in frames:
                    view = world.render(i)
                    rgb8, depth_mm = world.sensor_images(i, view)
                    vis.add(world.frame_times[i], view.instance)
                    rec.write_frame(stamp_ns(sim, world.frame_times[i]), world.T_world_base(i), rgb8, depth_mm,
                                    view.instance)

    cast_runs = []
    for _ in range(3):
        cast_times: list[float] = []
        cast_only()
        cast_runs.append(sum(cast_times))
    t_cast = min(cast_runs)
    t_render = best_of(render_only)
    t_write = best_of(render_write)
    tris = sum(len(o.model.mesh.triangles) for o in world.scene.objects) + len(world.scene.background.triangles)
    print(f"preset {preset}: {len(world.scene.rooms)} rooms, {len(world.scene.objects)} objects, {tris} triangles; "
          f"world built in {t_build:.2f} s")
    print(f"{n} frames at {sim.width}x{sim.height} ({sim.width * sim.height} rays each), os.cpu_count()={os.cpu_count()}")
    print(f"  cast_rays only (baseline): {n / t_cast:7.1f} frames/s  ({1000 * t_cast / n:6.1f} ms/frame)")
    print(f"  render:                    {n / t_render:7.1f} frames/s  ({1000 * t_render / n:6.1f} ms/frame)"
          f"  = {t_render / t_cast:.2f} x the baseline time")
    print(f"  render + write (MCAP):     {n / t_write:7.1f} frames/s  ({1000 * t_write / n:6.1f} ms/frame)"
          f"  = {t_write / t_cast:.2f} x the baseline time")
    return 0


if __name__ == "__main__":
    args = sys.argv[1:]
    preset = "apartment"
    if "--preset" in args:
        k = args.index("--preset")
        preset = args[k + 1]
        del args[k:k + 2]
    sys.exit(main(int(args[0]) if args else 60, preset))
