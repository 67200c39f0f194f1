# `daaam sim --preset small`: the test-sized recording. Two rooms (kitchen, office) with
# ~25 objects of ~14 classes, one object moved, one removed, one appearing, a walking person,
# 30 s at 10 Hz, 320x240. The robot spins in the kitchen, visits the office and comes back.
sim:
  rooms: [kitchen, office]
  duration_s: 30.0
  rate_hz: 10.0
  width: 320
  height: 240
  robot_speed_mps: 0.8
  robot_turn_rate_dps: 90.0
  moved_objects: 1
  removed_objects: 1
  appeared_objects: 1
  person_walks: 1
  questions_per_type: 4
