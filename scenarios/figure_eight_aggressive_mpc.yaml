# figure_eight_aggressive with rotors limited to 0.45 N (the nominal feedforward asks 0.576 N
# at t = 0: `planquad check` refuses it, fly it with --force), flown by the linear time-varying
# MPC at 100 Hz over 20 periods (docs/controllers.md, "MPC"). The LQR with clipping diverges
# on this (controller: {feedback: lqr, rate: 100}; or `planquad compare --controllers paper,mpc`).
name: figure_eight_aggressive_mpc
description: "Fast figure-eight, rotors limited to 0.45 N, linear time-varying MPC at 100 Hz"
duration: 26.0
trajectory: {type: figure_eight, width: 3.0, height: 1.0, period: 13.0}
plant:
  mass: 0.5
  gravity: 1.05
  inertia: 1.7
  arm: 1.01
  actuator: {time_constant: 0.001, gain: 0.995, thrust_min: 0.0, thrust_max: 0.45}
controller: {feedback: mpc, horizon: 20, rate: 100, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
