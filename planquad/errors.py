"""Errors meant for people: each carries the exit code the CLI returns."""


class PlanquadError(Exception):
    """Base of the errors the CLI reports as one line, without a traceback."""

    exit_code = 1


class ScenarioError(PlanquadError):
    """A scenario file that cannot be read or does not validate."""

    exit_code = 2


class InfeasibleReference(PlanquadError):
    """A reference the vehicle cannot fly: free fall, |theta| >= 90 deg, negative thrust."""

    exit_code = 1


class SimulationDiverged(PlanquadError):
    """The simulated state left the bounds the scenario allows, or became non-finite."""

    exit_code = 1


class OutputError(PlanquadError):
    """An output that may not be written: it exists (no --force) or its folder is missing."""

    exit_code = 2


class DesignError(PlanquadError, ValueError):
    """The controller cannot be designed for this model and these weights (no stabilising ARE)."""

    exit_code = 1
