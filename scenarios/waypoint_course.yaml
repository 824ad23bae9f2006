# A minimum-snap course through six waypoints, times allocated from speed and
# acceleration limits; nominal plant, feedforward only. Expected: perfect tracking
# (about 1e-11 m), as in Case A.
name: waypoint_course
description: "Minimum-snap waypoint course, timed from limits; nominal plant, feedforward only"
duration: 30.0
trajectory:
  type: waypoints
  points: [[0, 0], [1.5, 0.5], [2.5, 1.5], [1.5, 2.5], [0, 2.0], [-1, 1]]
  max_speed: 0.5
  max_acceleration: 0.25
  hold_end: true
controller: {feedback: none}
