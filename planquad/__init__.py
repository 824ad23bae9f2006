"""planquad: inversion-based feedforward plus time-varying LQR for a planar quadrotor.

The paper's method (flat-output inversion, frozen-time LQR along the reference)
simulated in MuJoCo, with every run logged to MCAP; and a harness for your own
controllers and trajectories (docs/api.md):

    import planquad
    scenario = planquad.load_scenario("scenarios/case_b.yaml")
    result = planquad.fly(scenario)                    # result.steps.x: (20000, 6)
    planquad.compare(scenario, ["paper", "integral", "examples.cascaded:make"])

The names below are the public API; everything else is internal. They are loaded
on first use, so `import planquad` costs almost nothing and runs no user code. The
folders are the layers (docs/architecture.md).
"""

# ruff: noqa: F401  (the TYPE_CHECKING imports below re-export the public names for type checkers)
from __future__ import annotations

import importlib
import os
import sys
from typing import TYPE_CHECKING

from planquad import numerics
from planquad.version import __version__

# numpy's and OpenBLAS's kernels pinned to x86-64-v3 before either loads, so that a log's bits
# do not depend on the CPU (planquad/numerics.py); a process that imported numpy first is told.
if not numerics.pin():
    numerics.warn_if_unpinned()

# Headless rendering (render_log) through EGL unless the user chose a backend; MuJoCo reads
# this when it is first imported, so it must be set before anything imports mujoco.
# (numerics.gl_chosen_here: planquad, not the user, chose it; a run that renders nothing then loads
# MuJoCo without it: planquad.cli.app.mujoco_without_gl.)
numerics.gl_chosen_here = "mujoco" not in sys.modules and "MUJOCO_GL" not in os.environ
if "mujoco" not in sys.modules:
    os.environ.setdefault("MUJOCO_GL", "egl")

# public name: the module that defines it
_EXPORTS = {
    "load_scenario": "planquad.api", "parse_scenario": "planquad.api", "check": "planquad.api", "retime": "planquad.api",
    "fly": "planquad.api", "compare": "planquad.api", "sweep": "planquad.api", "read_log": "planquad.api",
    "replay": "planquad.api", "plot_logs": "planquad.api", "render_log": "planquad.api",
    "Comparison": "planquad.api", "ReplayReport": "planquad.api",
    "Scenario": "planquad.scenario.model",
    "SweepSpec": "planquad.scenario.sweep_spec",
    "Controller": "planquad.controllers.protocol", "Command": "planquad.controllers.protocol",
    "Reference": "planquad.controllers.protocol", "NativeController": "planquad.controllers.compiled",
    "Trajectory": "planquad.reference.protocol",
    "RunResult": "planquad.experiments.run", "RunSummary": "planquad.experiments.summary",
    "SweepResult": "planquad.experiments.sweep", "RunLog": "planquad.logs.reader",
    "FlightReport": "planquad.reference.feasibility", "RetimeReport": "planquad.experiments.retiming",
    "Vehicle": "planquad.vehicle.params", "Actuator": "planquad.vehicle.params",
    "PlanquadError": "planquad.errors", "ScenarioError": "planquad.errors",
    "ControllerError": "planquad.errors", "SimulationDiverged": "planquad.errors",
    "InfeasibleReference": "planquad.errors", "LogError": "planquad.errors",
    "VerifyFailed": "planquad.errors", "NotProvableHere": "planquad.errors", "NotResimulable": "planquad.errors", "NumericsWarning": "planquad.errors",
    "factory": "planquad.factories", "UntrustedCode": "planquad.factories",
}
_ALIASES = {"FlightReport": "Report"}     # public name: its name in its module

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'planquad' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), _ALIASES.get(name, name))
    globals()[name] = value          # looked up once
    return value


def __dir__():
    return sorted(__all__)


if TYPE_CHECKING:   # for type checkers and IDEs: the same names, imported eagerly
    from planquad.api import (Comparison, ReplayReport, check, compare, fly, load_scenario, parse_scenario,
                              plot_logs, read_log, render_log, replay, retime, sweep)
    from planquad.controllers.compiled import NativeController
    from planquad.controllers.protocol import Command, Controller, Reference
    from planquad.errors import (ControllerError, InfeasibleReference, LogError, NotProvableHere, NotResimulable,
                                 NumericsWarning,
                                 PlanquadError, ScenarioError, SimulationDiverged, VerifyFailed)
    from planquad.experiments.retiming import RetimeReport
    from planquad.experiments.run import RunResult
    from planquad.factories import UntrustedCode, factory
    from planquad.experiments.summary import RunSummary
    from planquad.experiments.sweep import SweepResult
    from planquad.logs.reader import RunLog
    from planquad.reference.feasibility import Report as FlightReport
    from planquad.reference.protocol import Trajectory
    from planquad.scenario.model import Scenario
    from planquad.scenario.sweep_spec import SweepSpec
    from planquad.vehicle.params import Actuator, Vehicle
