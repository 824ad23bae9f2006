"""planquad: inversion-based feedforward plus time-varying LQR for a planar quadrotor.

The paper's method (flat-output inversion, frozen-time LQR along the reference)
simulated in MuJoCo, with every run logged to MCAP.
"""

__version__ = "0.1.0"
