# A landing descent of a 0.5 kg class vehicle (aerodynamics: preset half_kg, 0.10 m rotors) from
# 2 m to 0.15 m above the ground, where Cheeseman–Bennett ground effect gives each rotor about
# 3 % more thrust (z/R = 1.5); the model gets a ground plane at height 0 (docs/aerodynamics.md).
name: landing_ground_effect
description: "Descent from 2 m to 0.15 m above the ground with ground effect, half_kg aerodynamics"
duration: 10.0
timestep: 0.001
trajectory: {type: rest_to_rest, start: [0.0, 2.0], end: [0.0, 0.15], duration: 6.0, hold_end: true}
model: {mass: 0.5, gravity: 9.81, inertia: 0.00368, arm: 0.17}
plant:
  actuator: {time_constant: 0.02, thrust_max: 6.0}
controller:
  feedback: lqr
aerodynamics:
  preset: half_kg
  ground_effect: true
  ground_height: 0.0
log: logs/landing_ground_effect.mcap
