# mine/newuser30_fig8.yaml, re-timed by planquad (margin 0.1 of the rotor range): uniform, 1.5973x the duration (10 s -> 15.973 s)
name: newuser30_fig8_full
description: "0.5 kg quad, 2 m figure-eight at 0.5 Hz re-timed 1.5973x; model error, 20 ms rotor lag, sensors + EKF at 100 Hz 10 ms late, 3 m/s wind (newuser30)"
duration: 15.973
timestep: 0.001
trajectory:
  type: retimed
  reference:
    type: figure_eight
    width: 2.0
    height: 1.0
    period: 2.0
    center:
    - 0.0
    - 2.0
  duration: 15.973
  rates:
  - 0.6260564702936204
model:
  mass: 0.5
  gravity: 9.81
  inertia: 0.0025
  arm: 0.17
plant:
  mass: 0.55
  inertia: 0.003
  arm: 0.165
  actuator:
    time_constant: 0.02
    gain: 0.97
    thrust_max: 6.0
controller:
  feedback: lqr
  rate: 100
  delay: 0.01
sensors:
  position: {rate: 100, std: [0.002, 0.002], seed: 1}
  attitude: {rate: 500, std: 0.002, seed: 2}
  rate: {rate: 500, std: 0.005, bias: 0.002, seed: 3}
estimator:
  type: kalman
  rotor_time_constant: 0.02
  model_error: true
aerodynamics: {preset: half_kg}
wind:
  mean: [3.0, 0.0]
  turbulence: {severity: light, altitude: 2.0, airspeed: 3.0, seed: 1}
log: logs/newuser30_fig8_full.mcap
