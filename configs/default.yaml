# daaam default configuration. Every key is documented in its dataclass
# (daaam_cli/<stage>/config.py); `daaam config show` prints the resolved values.
runtime:
  seed: 0
ingest:
  format: auto
  sync_tolerance_s: 0.02
  pose_tolerance_s: 0.05
  stride: 1
  row_group_frames: 64
query:
  base_url: null
  model: null
  api_key_env: OPENAI_API_KEY
  timeout_s: 120.0
  max_retries: 3
  backoff_s: 1.0
  max_steps: 12
  temperature: null
  max_tokens: null
  top_k: 10
  radius_m: 2.0
  trajectory_poses: 10
sim:
  seed: 0
  rooms: [kitchen, office]
  room_size_m: [4.0, 5.0]
  duration_s: 30.0
  rate_hz: 10.0
  time_origin_ns: 1700000000000000000
  width: 640
  height: 480
  fx: null
  fy: null
  camera_height_m: 1.2
  camera_pitch_deg: 15.0
  robot_speed_mps: 0.6
  robot_turn_rate_dps: 60.0
  moved_objects: 1
  removed_objects: 1
  appeared_objects: 1
  person_walks: 1
  depth_noise_base_m: 0.001
  depth_noise_scale: 0.0015
  depth_dropout: 0.002
  visibility_min_pixels: 50
  questions_per_type: 4
  compression: zstd
