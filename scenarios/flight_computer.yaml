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
# The filter flies on the nominal model, which is wrong (the plant has half its mass, 1.7 times its
# inertia): model_error adds the plant's thrust and torque scales and an unmodelled acceleration
# to its state, which it identifies (1.99, 0.591, a_Z = -0.05 within a second or two); the gyro's
# bias (its turn-on spread gyro_bias_std) is in its state too, and the rotors' 1 ms lag in its
# prediction. The white accelerations' densities cover the light turbulence's force. Over 50
# seeds: NEES mean 5.95 against 6 (in its band on 95.5 % of the steps), Zdot unbiased (-0.03 sigma)
# (docs/flight_computer.md, tests/avionics/test_flight_computer_consistency.py).
estimator:
  type: kalman
  process_noise_density: [2.0e-6, 1.0e-5, 0.0]          # m²/s³, m²/s³, rad²/s³
  gyro_bias_std: 0.002                                   # rad/s
  rotor_time_constant: 0.001                             # s, the rotors' lag (plant.actuator)
  model_error: true
  model_error_density: [1.0e-7, 1.0e-5, 5.0e-6, 1.0e-8]  # rho_F 1/s, a_X, a_Z m²/s⁵, rho_M 1/s
disturbances:
  - {type: dryden, severity: light, altitude: 10, airspeed: 5, drag: [0.005, 0.005], seed: 4}
