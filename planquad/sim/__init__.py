"""The simulation: the only MuJoCo adapter (plant), the engines (continuous, sampled), disturbances.

No YAML and no MCAP here: an engine takes a plant, a law and x0, and hands each
block of steps (planquad.sim.records.StepBlock) to a sink.
"""
