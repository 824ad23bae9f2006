"""Controllers: the tabulated tracking law and its one per-step algebra, Riccati, gain schedules, margins.

No MjData and no files here: the engines (planquad.sim) evaluate these.
"""
