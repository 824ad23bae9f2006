# scenarios/flight_computer.yaml as 0.5.0 shipped it, 0.25 s: its EKF's process_noise was a
# random acceleration held per physics step, without a gyro bias state
# (tests/data/releases/README.md; planquad.version.BEFORE_HELD_NOISE).
name: flight_computer_050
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
estimator: {type: kalman, process_noise: [3.0, 3.0, 3.0]}
disturbances:
  - {type: dryden, severity: light, altitude: 10, airspeed: 5, drag: [0.005, 0.005], seed: 4}
  - {type: white_force, std: [0.01, 0.01], seed: 6}
