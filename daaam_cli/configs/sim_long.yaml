# `daaam sim --preset long`: a scale test. Six rooms, ~75 objects, 30 minutes at 10 Hz
# (18,000 frames) at 320x240; the robot keeps touring random rooms, with several events.
sim:
  rooms: [kitchen, living room, office, bedroom, dining room, study]
  room_size_m: [4.0, 5.5]
  duration_s: 1800.0
  rate_hz: 10.0
  width: 320
  height: 240
  robot_speed_mps: 0.6
  robot_turn_rate_dps: 60.0
  moved_objects: 4
  removed_objects: 3
  appeared_objects: 3
  person_walks: 6
  questions_per_type: 10
