# An aggressive figure-eight: 3 m x 1 m in 13 s, the fastest this size the vehicle can
# fly (the feedforward needs 0.07 N on the weaker rotor, of 0.5 N in hover: the torque,
# J_y = 1 at l = 1, is what limits it). Case B's plant and lag, feedforward + LQR.
# Expected: flyable (planquad check), tracked with a bounded error.
name: figure_eight_aggressive
description: "Fast figure-eight on Case B's uncertain plant, feedforward + LQR"
duration: 26.0
trajectory: {type: figure_eight, width: 3.0, height: 1.0, period: 13.0}
plant:
  mass: 0.5
  gravity: 1.05
  inertia: 1.7
  arm: 1.01
  actuator: {time_constant: 0.001, gain: 0.995}
controller: {feedback: lqr, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}   # the paper's weights
