# Case B flown by a flight computer: the law at 500 Hz down to 1 Hz, its command held
# (ZOH) and landing 0, 100 or 200 ms late (docs/controllers.md, "Control rate and latency").
# gain: discrete — the discrete design: ZOH model at the control period, DARE, the delay predicted
name: case_b_rates_discrete
duration: 20.0
timestep: 0.001
integrator: RK4
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant:
  mass: 0.5
  gravity: 1.05
  inertia: 1.7
  arm: 1.01
  actuator: {time_constant: 0.001, gain: 0.995}
controller:
  feedback: lqr
  Q: [10, 10, 10, 10, 10, 10]
  R: [1, 1]
  gain: discrete
  rate: 100
sweep:
  grid:
    controller.rate: [500, 100, 50, 25, 10, 5, 4, 3.3333333333333335, 2.857142857142857, 2.5, 2, 1.25, 1]
    controller.delay: [0.0, 0.1, 0.2]
