# Everything of the air and the rotors at once (docs/aerodynamics.md): a 0.5 kg class vehicle
# (RotorPy's Hummingbird, each planar rotor one of its rotor pairs) with its aerodynamics
# (parasitic and rotor drag, induced drag, translational lift) and motors with a speed
# (tau_m 5 ms, k_T and k_Q twice RotorPy's per-rotor values, 0..1500 rad/s), flying a
# figure-eight at 2 m through a 3 m/s mean wind growing with height (power law), light
# von Kármán turbulence with its rotational gust, and a 1 − cos gust at 6 s. The drag-aware
# feedforward inverts the rotor drag (in still air); the feedback holds the rest.
name: air_and_motors
description: "0.5 kg vehicle, aerodynamics + motors, figure-eight in a wind profile, von Kármán turbulence and a gust"
duration: 12.0
timestep: 0.001
trajectory: {type: figure_eight, width: 6.0, height: 2.0, period: 8.0, center: [0.0, 2.0]}
model: {mass: 0.5, gravity: 9.81, inertia: 0.00368, arm: 0.17}
plant:
  actuator:
    model: motor
    time_constant: 0.005          # s, RotorPy hummingbird tau_m
    thrust_coefficient: 1.114e-5  # N/(rad/s)^2: 2 x k_eta
    torque_coefficient: 2.72e-7   # N m/(rad/s)^2: 2 x k_m
    speed_min: 0.0
    speed_max: 1500.0             # rad/s
aerodynamics:
  preset: half_kg
wind:
  mean: [1.0, 0.0]                                      # m/s, plus the profile below
  profile: {speed: 2.0, height: 2.0, exponent: 0.143}   # w_X += 2 (h / 2 m)^(1/7)
  turbulence: {model: von_karman, severity: light, altitude: 2.0, airspeed: 5.0, seed: 3}
  gusts:
    - {amplitude: [3.0, -1.0], start: 6.0, duration: 0.8, shape: pulse}
controller:
  feedforward: drag_aware
  lag_compensation: true
log: logs/air_and_motors.mcap
