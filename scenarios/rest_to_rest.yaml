# A rest-to-rest move from (0, 0) to (2, 1) in 8 s (degree-11, C5), then hover there.
# Case B's plant with feedforward + LQR. Expected: flyable, small error at rest.
name: rest_to_rest
description: "Rest-to-rest move on Case B's plant, feedforward + LQR"
duration: 12.0
trajectory: {type: rest_to_rest, start: [0, 0], end: [2, 1], duration: 8.0, hold_end: true}
plant:
  mass: 0.5
  gravity: 1.05
  inertia: 1.7
  arm: 1.01
  actuator: {time_constant: 0.001, gain: 0.995}
controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}   # the paper's weights
