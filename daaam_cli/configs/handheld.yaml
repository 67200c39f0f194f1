# Preset for hand-held RGB-D recordings in bags / MCAP files (dataset folders such as 7-Scenes,
# TUM RGB-D, Replica and ICL-NUIM are recognised as hand-held without it):
#   daaam run SRC --out RUN --config configs/handheld.yaml
# The "robot" is a person carrying the camera: a smaller footprint (map.places.handheld_radius_m),
# and the floor along the walked path counts as traversable even where the camera never looked
# down at it (map.places.handheld_trajectory_radius_m).
map:
  places:
    platform: handheld
