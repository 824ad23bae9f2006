"""Experiments: assembling plant, law and x0 from a Scenario; run, compare, sweep (+ Dask), replay.

No argparse and no terminal text here: the CLI (planquad.cli) formats what these return.
"""
