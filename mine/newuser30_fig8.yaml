name: newuser30_fig8
description: "0.5 kg quad, 2 m figure-eight at 0.5 Hz"
duration: 10.0
timestep: 0.001
trajectory: {type: figure_eight, width: 2.0, height: 1.0, period: 2.0, center: [0.0, 2.0]}
model: {mass: 0.5, gravity: 9.81, inertia: 0.0025, arm: 0.17}
plant:
  actuator: {time_constant: 0.02, thrust_max: 6.0}
controller: {feedback: lqr}
log: logs/newuser30_fig8.mcap
