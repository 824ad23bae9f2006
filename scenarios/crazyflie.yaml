# A Crazyflie-scale vehicle in SI units on a 2 m x 1 m figure-eight, with no weights given:
# Bryson's rule fits Q and R to it (docs/controllers.md, "Choosing weights"). With the paper's
# Q = 10·I, R = I instead, its rotors chatter bang-bang and `planquad run` warns.
name: crazyflie
description: "Crazyflie-scale quadrotor (30 g, 4.6 cm arm, 20 ms rotors, 0.3 N) on a figure-eight, derived weights"
duration: 20.0
timestep: 0.001
trajectory: {type: figure_eight, width: 2.0, height: 1.0, period: 10.0, center: [0.0, 1.0]}
model: {mass: 0.03, gravity: 9.81, inertia: 1.4e-5, arm: 0.046}
plant:
  actuator: {time_constant: 0.02, thrust_max: 0.3}
