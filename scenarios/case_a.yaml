# Paper §5, Case A: no model uncertainty, no actuator lag, feedforward only.
# The paper gives no reference trajectory; planquad's default is a circle of
# radius 1 m and period 4π s (ω = 0.5 rad/s). Expect "perfect tracking":
# max position error around 1e-11 m over 20 s with RK4 at 1 ms.
name: case_a
description: "Paper Case A: nominal plant, ideal thrust, feedforward only"
duration: 20.0
timestep: 0.001
integrator: RK4
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
controller:
  feedback: none
log: logs/case_a.mcap
