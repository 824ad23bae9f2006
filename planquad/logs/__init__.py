"""Run logs: writing MCAP while a run goes, reading it back (one-line errors), provenance.

No engine internals here: a log is StepBlocks (planquad.sim.records) plus attachments.
Re-simulating a log to verify it is an experiment: planquad.experiments.replay.
"""
