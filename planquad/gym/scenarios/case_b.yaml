# Paper §5, Case B: Table 1's real plant (m = 0.5, g = 1.05, J_y = 1.7, l = 1.01)
# against the nominal model (all 1), rotor lag G_a(s) = 0.995 / (0.001 s + 1),
# feedforward + frozen-time LQR with Q = 10·I, R = I. Same default circle as Case A.
name: case_b
description: "Paper Case B: Table 1 uncertainty and actuator lag, feedforward + LQR"
duration: 20.0
timestep: 0.001
integrator: RK4
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant:
  mass: 0.5
  gravity: 1.05
  inertia: 1.7
  arm: 1.01
  actuator: {time_constant: 0.001, gain: 0.995}
controller:
  feedback: lqr
  Q: [10, 10, 10, 10, 10, 10]
  R: [1, 1]
log: logs/case_b.mcap
