# Preset for hand-held RGB-D recordings (7-Scenes, TUM RGB-D, ScanNet-style sequences):
#   daaam run SRC --out RUN --config configs/handheld.yaml
# The "robot" is a person carrying the camera: a smaller footprint, and the floor along the
# walked path counts as traversable even where the camera never looked down at it.
map:
  places:
    robot_radius_m: 0.15
    trajectory_radius_m: 0.4
