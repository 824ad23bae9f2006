# A Crazyflie-class planar vehicle (30 g, 4.6 cm arm) on a 20 m x 5 m figure-eight at 5 m/s mean
# speed (5.85 m/s at the crossing), with RotorPy's Crazyflie rotor drag: each planar rotor is one
# of its rotor pairs, so k_T, k_d, k_z are twice RotorPy's per-rotor 2.3e-8, 1.025e-6, 7.553e-7
# (hover then turns each at 1788 rad/s, as RotorPy's does). At 5 m/s the H-force is ~0.037 N,
# an eighth of the weight. The drag-aware feedforward inverts it (docs/aerodynamics.md,
# "Drag-aware feedforward"); the gains are linearised with it. With `feedforward: inversion`
# instead, the same run shows what ignoring the drag costs.
name: figure_eight_drag
description: "Crazyflie-class figure-eight at 5 m/s with rotor drag, drag-aware feedforward + LQR"
duration: 19.0
timestep: 0.001
trajectory: {type: figure_eight, width: 20.0, height: 5.0, period: 9.5, center: [0.0, 5.0]}
model: {mass: 0.03, gravity: 9.81, inertia: 1.4e-5, arm: 0.046}
plant:
  actuator: {thrust_max: 0.3}
aerodynamics:
  preset: crazyflie    # rotor_drag k_d 2.05e-6, induced_drag k_z 1.51e-6 N/(rad/s * m/s), k_T 4.6e-8 N/(rad/s)^2 per planar rotor
controller:
  feedforward: drag_aware
