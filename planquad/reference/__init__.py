"""The reference: the trajectory protocol, its shapes, the inversion (eqs. 11, 17, 20), feasibility.

No MuJoCo and no gains here.
"""
