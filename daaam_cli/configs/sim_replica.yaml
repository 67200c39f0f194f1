# `daaam sim --preset replica --mesh office0_mesh.ply --trajectory traj.txt`: render a
# Replica (NICE-SLAM layout) mesh along its trajectory with Replica's camera (cam_params.json:
# 1200x680, fx = fy = 600) and a clean depth sensor, at Replica's nominal 30 Hz.
sim:
  width: 1200
  height: 680
  fx: 600.0
  fy: 600.0
  cx: 599.5
  cy: 339.5
  rate_hz: 30.0
  max_depth_m: 10.0
  depth_noise_base_m: 0.0
  depth_noise_scale: 0.0
  depth_dropout: 0.0
