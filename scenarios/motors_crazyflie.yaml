# A Crazyflie 2.0 on a 2 m x 1 m figure-eight with motors that have a speed (docs/aerodynamics.md,
# "Motors"). Motor and vehicle parameters from RotorPy 3.0.0's rotorpy/vehicles/crazyflie_params.py
# (Forster 2015, "System Identification of the Crazyflie 2.0 Nano Quadrocopter"; Eschmann et al.
# 2024 for tau_m): mass 0.03 kg, Iyy 1.43e-5 kg m^2, k_eta 2.3e-8 N/(rad/s)^2, k_m 7.8e-10
# N m/(rad/s)^2, tau_m 0.072 s, rotor speeds 0..2500 rad/s, arm d = 0.043 m in the x configuration.
# Planar embedding (pitch about body y): each planquad rotor is the pair of Crazyflie rotors on
# one side (rotors 3, 4 at body x = -d/sqrt 2; rotors 1, 2 at +d/sqrt 2), so k_T = 2 k_eta,
# k_Q = 2 k_m and l = d/sqrt 2 = 0.030406 m; hover then needs 1788.5 rad/s, RotorPy's own
# initial rotor speed. Weights by Bryson's rule; the feedforward inverts the motors exactly.
name: motors_crazyflie
description: "Crazyflie 2.0 with motor speed dynamics (RotorPy's parameters) on a figure-eight"
duration: 20.0
timestep: 0.001
trajectory: {type: figure_eight, width: 2.0, height: 1.0, period: 10.0, center: [0.0, 1.0]}
model: {mass: 0.03, gravity: 9.81, inertia: 1.43e-5, arm: 0.030406}
plant:
  actuator:
    model: motor
    time_constant: 0.072          # s (tau_m)
    thrust_coefficient: 4.6e-8    # N/(rad/s)^2: 2 x k_eta
    torque_coefficient: 1.56e-9   # N m/(rad/s)^2: 2 x k_m
    speed_min: 0.0                # rad/s
    speed_max: 2500.0             # rad/s
controller:
  lag_compensation: true
log: logs/motors_crazyflie.mcap
