# Case B sampled per step with integral action, wind and sensor noise, 0.25 s, Q and R omitted
# (before 0.3.0: 10 I and I): a log written by a release's last commit (tests/data/releases/README.md).
name: step_disturbed
duration: 0.25
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
controller: {feedback: lqr, sampling: step, integral: true}
disturbances:
  - {type: wind, force: [0.05, -0.02]}
  - {type: sensor_noise, std: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001], seed: 3}
