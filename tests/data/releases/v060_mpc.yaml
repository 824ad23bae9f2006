# Written by planquad 0.6.0 (tests/data/releases/README.md): the MPC whose terminal cost was
# scipy's DARE stage by stage (planquad.version.BEFORE_MPC_DOUBLING); rotors 0–0.45 N on the
# aggressive figure-eight, 100 Hz, 10 stages, 0.25 s.
name: v060_mpc
duration: 0.25
trajectory: {type: figure_eight, width: 3.0, height: 1.0, period: 13.0}
plant:
  mass: 0.5
  gravity: 1.05
  inertia: 1.7
  arm: 1.01
  actuator: {time_constant: 0.001, gain: 0.995, thrust_min: 0.0, thrust_max: 0.45}
controller: {feedback: mpc, horizon: 10, rate: 100, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
log: logs/v060_mpc.mcap
