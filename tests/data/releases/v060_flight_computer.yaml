# scenarios/flight_computer.yaml as 0.6.0 shipped it, 0.25 s: its EKF's gain and NEES went through
# numpy's LAPACK solve (tests/data/releases/README.md; planquad.version.BEFORE_FIXED_SOLVE).
name: flight_computer_060
duration: 0.25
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
estimator:
  type: kalman
  process_noise_density: [2.0e-6, 1.0e-5, 0.0]          # m²/s³, m²/s³, rad²/s³
  gyro_bias_std: 0.002                                   # rad/s
  rotor_time_constant: 0.001                             # s, the rotors' lag (plant.actuator)
  model_error: true
  model_error_density: [1.0e-7, 1.0e-5, 5.0e-6, 1.0e-8]  # rho_F 1/s, a_X, a_Z m²/s⁵, rho_M 1/s
disturbances:
  - {type: dryden, severity: light, altitude: 10, airspeed: 5, drag: [0.005, 0.005], seed: 4}
