# Hover in a 5 m/s mean wind with light Dryden turbulence, felt through the aerodynamics of a
# 0.5 kg class vehicle (aerodynamics: preset half_kg, RotorPy's Hummingbird per planar rotor
# pair; docs/aerodynamics.md). The paper's law has no model of the drag: the feedback alone
# holds the vehicle against it (set controller.integral: true, or adaptation: true, to compare).
name: wind_hover
description: "Hover at 2 m in a 5 m/s mean wind with light Dryden turbulence, half_kg aerodynamics"
duration: 20.0
timestep: 0.001
trajectory: {type: hover, position: [0.0, 2.0]}
model: {mass: 0.5, gravity: 9.81, inertia: 0.00368, arm: 0.17}
plant:
  actuator: {time_constant: 0.02, thrust_max: 6.0}
controller:
  feedback: lqr
aerodynamics:
  preset: half_kg
wind:
  mean: [5.0, 0.0]
  turbulence: {severity: light, altitude: 2.0, airspeed: 5.0, seed: 1}
log: logs/wind_hover.mcap
