# Case B (paper §5) with its rotors limited to 0.3 N each, flown by the linear time-varying
# MPC at 100 Hz over 20 periods (docs/controllers.md, "MPC"): the rotor limits are hard
# constraints on the thrust deviations about the feedforward. The nominal feedforward asks 0.541 N
# at t = 0 (above 0.3 N): `planquad check` refuses it, fly it with --force.
name: case_b_mpc
description: "Case B, rotors limited to 0.3 N, linear time-varying MPC at 100 Hz"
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
  actuator: {time_constant: 0.001, gain: 0.995, thrust_min: 0.0, thrust_max: 0.3}
controller:
  feedback: mpc
  horizon: 20
  rate: 100
  Q: [10, 10, 10, 10, 10, 10]
  R: [1, 1]
log: logs/case_b_mpc.mcap
