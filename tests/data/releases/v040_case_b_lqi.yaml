# Case B flown by examples/lqi.py (a user's controller with two states and two signals), 0.25 s: a
# log written by a release's last commit (tests/data/releases/README.md).
name: case_b_lqi
duration: 0.25
description: "Case B's plant under the example LQI controller (its own integral states)"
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
controller: {type: python, factory: "examples.lqi:make", params: {q_integral: 200}}
