# Written by planquad 0.7.0 (tests/data/releases/README.md): an episode of planquad.gym.TrackEnv
# (the zero residual, log_dir=) of Case B on the flight computer at the physics rate, hit at
# t = 0.02 s by a gust of 1e300 N along Z. MuJoCo warns "Nan, Inf or huge value in QACC at DOF 1"
# (lastinfo 1, which 0.7.0 read as the count: seen); the episode ends at the next step, its
# summary's reason worded as 0.7.0's gym worded it, "MuJoCo warning in the step before t = …",
# without the warning's name (planquad.version.BEFORE_NAMED_GYM_WARNINGS).
name: v070_gym_warning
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
controller: {feedback: lqr, Q: [10, 10, 10, 10, 10, 10], R: [1, 1], rate: 1000, sampling: step}
disturbances: [{type: gust, force: [0.0, 1.0e+300], start: 0.02, duration: 0.001}]
