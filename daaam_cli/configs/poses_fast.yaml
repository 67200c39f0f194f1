# Preset for estimating poses fast (recordings without poses; see `ingest.poses`):
#   daaam run SRC --out RUN --config configs/poses_fast.yaml
# Tracks at a quarter of the image size against a 3 cm model: about 3× faster than the default,
# with roughly twice its drift (benchmarks/bench_poses.py).
ingest:
  estimate:
    resolution_scale: 0.25
    voxel_size_m: 0.03
