# daaam default configuration. Every key is documented in its dataclass
# (daaam_cli/<stage>/config.py); `daaam config show` prints the resolved values.
runtime:
  num_threads: 1
  seed: 0
ingest:
  format: auto
  sync_tolerance_s: 0.02
  pose_tolerance_s: 0.05
  stride: 1
  row_group_frames: 64
