# Written by planquad 0.7.0 (tests/data/releases/README.md): Case B on the flight computer at the
# physics rate, hit at t = 0.02 s by a gust of 1e300 N along X. MuJoCo warns "Nan, Inf or huge value
# in QACC at DOF 0" (mjWarningStat lastinfo 0, number 1); 0.7.0 read lastinfo as the count, missed
# it, and stopped the run at the next step on the position bound (planquad.version.BEFORE_WARNING_COUNT).
name: v070_warning
duration: 1.0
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
controller: {feedback: lqr, Q: [10, 10, 10, 10, 10, 10], R: [1, 1], rate: 1000}
disturbances: [{type: gust, force: [1.0e+300, 0.0], start: 0.02, duration: 0.001}]
log: logs/v070_warning.mcap
