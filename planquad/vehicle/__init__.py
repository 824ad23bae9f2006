"""The vehicle: its parameters, the equations of motion (eq. 3/5) and the mixer (eqs. 1, 6).

No MuJoCo and no files here: the MJCF adapter is planquad.sim.plant.
"""
