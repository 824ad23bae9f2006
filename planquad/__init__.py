"""planquad: inversion-based feedforward plus time-varying LQR for a planar quadrotor.

The paper's method (flat-output inversion, frozen-time LQR along the reference)
simulated in MuJoCo, with every run logged to MCAP. The folders are the layers
(docs/architecture.md): vehicle, reference, controllers, sim, logs, scenario,
experiments, viz, cli; imports point one way only, from the CLI down to the vehicle.
"""

from planquad.version import __version__

__all__ = ["__version__"]
