# `daaam sim --preset apartment`: the demo recording. Four rooms on a 2x2 grid joined by
# doors, ~50 objects, two moved objects, a removal, an appearance and two walks of a person,
# 2 minutes at 10 Hz, 640x480.
sim:
  rooms: [kitchen, living room, office, bedroom]
  room_size_m: [4.0, 5.5]
  duration_s: 120.0
  rate_hz: 10.0
  width: 640
  height: 480
  robot_speed_mps: 0.6
  robot_turn_rate_dps: 60.0
  moved_objects: 2
  removed_objects: 1
  appeared_objects: 1
  person_walks: 2
  questions_per_type: 6
