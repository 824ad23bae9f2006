# Case B with an uncertain plant: 1,000 real plants around Table 1's, mass uniform over
# [0.3, 1.2], inertia normal(1.7, 0.2), the rotor lag's time constant log-uniform over
# [0.5 ms, 5 ms]. planquad sweep scenarios/case_b_monte_carlo.yaml -o sweeps/mc
name: case_b_monte_carlo
description: "Case B's controller on 1,000 uncertain plants"
duration: 20.0
timestep: 0.001
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant:
  mass: 0.5
  gravity: 1.05
  inertia: 1.7
  arm: 1.01
  actuator: {time_constant: 0.001, gain: 0.995}
controller: {feedback: lqr, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
abort: {position_error: 2.0}
sweep:
  samples: 1000
  seed: 0
  vary:
    plant.mass: {uniform: [0.3, 1.2]}
    plant.inertia: {normal: [1.7, 0.2]}
    plant.actuator.time_constant: {loguniform: [0.0005, 0.005]}
