# A 0.5 kg vehicle (17 cm arm) on a 3 m x 1.5 m figure-eight, flown by a 100 Hz flight
# computer 20 ms late from motion capture, attitude and a biased gyro through the EKF.
name: half_kg_eight
description: "0.5 kg quad, figure-eight, 100 Hz flight computer, 20 ms latency, sensors + EKF"
duration: 10.0
timestep: 0.001
trajectory: {type: figure_eight, width: 3.0, height: 1.5, period: 8.0, center: [0.0, 2.0]}
model: {mass: 0.5, gravity: 9.81, inertia: 2.5e-3, arm: 0.17}
plant:
  mass: 0.55
  inertia: 2.8e-3
  actuator: {time_constant: 0.02, thrust_max: 6.0}
controller:
  rate: 100
  delay: 0.02
  gain: discrete          # the frozen continuous design diverges at 2.4 s with 20 ms latency
sensors:
  position: {rate: 100, std: [0.002, 0.002], seed: 1}
  attitude: {rate: 500, std: 0.002, seed: 2}
  rate: {rate: 500, std: 0.005, bias: 0.003, seed: 3}
estimator:
  type: kalman
  rotor_time_constant: 0.02
  model_error: true
log: logs/half_kg_eight.mcap
sweep:
  samples: 20
  seed: 0
  vary:
    plant.mass: {uniform: [0.45, 0.6]}
    plant.actuator.time_constant: {loguniform: [0.01, 0.04]}
    disturbances.seed: {integers: [0, 99]}
