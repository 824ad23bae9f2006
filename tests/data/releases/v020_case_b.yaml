# Case B, 0.25 s: a log written by a release's last commit (tests/data/releases/README.md).
name: case_b
duration: 0.25
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
controller: {feedback: lqr, Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}
