# Preset for estimating poses fast (recordings without poses; see `ingest.poses`):
#   daaam run SRC --out RUN --config configs/poses_fast.yaml
# Tracks at a quarter of the image size against a 3 cm model, re-rendered after every frame (at
# this size a model rendered every other frame loses the camera), on all cores. On the 7-Scenes
# kitchen (1000 frames, 2 cores): 84 ms per frame against the default's 159 ms on one core, ATE
# 7.5 cm against 3.95 cm (benchmarks/bench_poses.py).
ingest:
  estimate:
    resolution_scale: 0.25
    voxel_size_m: 0.03
    model_update_every: 1
    threads: 0
