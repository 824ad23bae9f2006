# Case B's plant and circle flown as a flight computer runs it (docs/flight_computer.md):
# the law at 100 Hz, its command landing 10 ms late, from motion capture (100 Hz), an
# attitude estimate and a biased gyro (500 Hz) through the Kalman filter, in light
# Dryden turbulence at 10 m.
name: flight_computer
description: "Case B by a 100 Hz flight computer, 10 ms late, from sensors through an EKF, in turbulence"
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
controller:
  Q: [10, 10, 10, 10, 10, 10]
  R: [1, 1]
  rate: 100
  delay: 0.01
sensors:
  position: {rate: 100, std: [0.002, 0.002], seed: 1}
  attitude: {rate: 500, std: 0.002, seed: 2}
  rate: {rate: 500, std: 0.005, bias: 0.002, seed: 3}
# Large process noise: it must cover the model error too (the plant has half the nominal
# mass); with 0.2 m/s² the filter trusts its model, its Ż is biased and Z errs 0.38 m.
estimator: {type: kalman, process_noise: [3.0, 3.0, 3.0]}
disturbances:
  - {type: dryden, severity: light, altitude: 10, airspeed: 5, drag: [0.005, 0.005], seed: 4}
