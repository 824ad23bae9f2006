name: newuser30_waypoints
duration: 30.0
trajectory:
  type: waypoints
  points: [[0, 1], [2, 2], [4, 1], [2, 0.5], [0, 1]]
  max_speed: 1.5
  max_acceleration: 2.0
  hold_end: true
model: {mass: 0.5, gravity: 9.81, inertia: 0.0025, arm: 0.17}
plant:
  mass: 0.6
  actuator: {time_constant: 0.02, thrust_max: 6.0}
log: logs/newuser30_waypoints.mcap
