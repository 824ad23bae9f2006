# Case B in a white force held per step (and a constant wind), 0.25 s, the continuous engine:
# a log written by 0.5.0, whose last RK4 stage of a step read the next step's draw
# (tests/data/releases/README.md; planquad.version.BEFORE_HELD_NOISE).
name: white_force_b
duration: 0.25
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
controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
disturbances:
  - {type: wind, force: [0.01, 0.0]}
  - {type: white_force, std: [0.2, 0.2], seed: 5}
