# Preset for estimating poses accurately (recordings without poses; see `ingest.poses`):
#   daaam run SRC --out RUN --config configs/poses_accurate.yaml
# A finer model (1.5 cm), updated and re-rendered after every frame, and more loop candidates:
# slower than the default (benchmarks/bench_poses.py).
ingest:
  estimate:
    voxel_size_m: 0.015
    model_update_every: 1
    model_blocks: 8000
    loop_candidates: 5
