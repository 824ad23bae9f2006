# Written by planquad 0.7.0 (tests/data/releases/README.md): the MPC's condensed QP solved by OSQP,
# its stage data in chunks of 32 control steps (planquad.version.BEFORE_MPC_FAST); rotors 0–0.45 N
# on the aggressive figure-eight, 100 Hz, 20 stages, 0.4 s (40 solves: the stage data cross two chunks).
name: v070_mpc
duration: 0.4
trajectory: {type: figure_eight, width: 3.0, height: 1.0, period: 13.0}
plant:
  mass: 0.5
  gravity: 1.05
  inertia: 1.7
  arm: 1.01
  actuator: {time_constant: 0.001, gain: 0.995, thrust_min: 0.0, thrust_max: 0.45}
controller: {feedback: mpc, horizon: 20, rate: 100, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
log: logs/v070_mpc.mcap
