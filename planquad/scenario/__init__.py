"""Scenarios (contract 1): the Scenario model, the YAML loader with line numbers, the sweep block.

Nothing here runs a simulation.
"""
