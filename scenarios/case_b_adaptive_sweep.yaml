# case_b_sweep.yaml's grid of real plants (mass × inertia, log-spaced over two decades
# each, Table 1's gravity, arm and rotor lag) under Case B's controller plus adaptation
# of the thrust and torque scales and gravity at the default rates (docs/controllers.md).
# A run that strays 2 m from the 1 m circle has failed.
# planquad sweep scenarios/case_b_adaptive_sweep.yaml -o sweeps/case_b_adaptive (docs/sweeps.md)
name: case_b_adaptive_sweep
description: "The adaptive controller (default rates) over the same mass x inertia grid"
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
controller: {feedback: lqr, adaptation: true, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
abort: {position_error: 2.0}
sweep:
  grid:
    plant.mass: [0.1, 0.15, 0.22, 0.32, 0.46, 0.68, 1.0, 1.5, 2.2, 3.2, 4.6, 6.8, 10.0]
    plant.inertia: [0.1, 0.18, 0.32, 0.56, 1.0, 1.8, 3.2, 5.6, 10.0, 18.0, 32.0]
