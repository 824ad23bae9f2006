"""`planquad compare`: several controllers on the same plant and reference, one table.

Each controller is the scenario with its controller fields replaced; each run
writes its own log, and the figures overlay them.
"""

from __future__ import annotations

import dataclasses
import pathlib

from planquad.controllers.tracking import Adaptation
from planquad.errors import OutputError, ScenarioError
from planquad.scenario.model import ControllerOptions, Scenario
from planquad.vehicle.params import Actuator

# name: (feedback, controller options, what it is)
CONTROLLERS = {
    "paper": ("lqr", ControllerOptions(), "inversion feedforward + frozen-time LQR (eq. 43)"),
    "ff_only": ("none", ControllerOptions(), "inversion feedforward alone"),
    "hover_lqr": ("lqr", ControllerOptions(feedforward="hover", gain="hover"),
                  "textbook baseline: LQR about hover, no feedforward"),
    "finite_horizon": ("lqr", ControllerOptions(gain="finite_horizon", Qf="are"),
                       "feedforward + finite-horizon TVLQR (Qf = ARE at the horizon)"),
    "lag_compensated": ("lqr", ControllerOptions(lag_compensation=Actuator()),
                        "the paper's law with the rotor lag inverted in the command"),
    "integral": ("lqr", ControllerOptions(integral=(1000.0, 1000.0)),
                 "the paper's law with integral action (LQI) on the X and Z errors, anti-windup"),
    "adaptive": ("lqr", ControllerOptions(adaptation=Adaptation()),
                 "the paper's law with adaptive thrust and torque scales and gravity offset"),
}


def variant(scenario: Scenario, name: str) -> Scenario:
    """The scenario flown by controller `name` (see CONTROLLERS)."""
    if name not in CONTROLLERS:
        raise ScenarioError(f"--controllers: unknown controller {name!r} "
                            f"(expected some of: {', '.join(CONTROLLERS)})")
    feedback, options, _ = CONTROLLERS[name]
    if options.lag_compensation is not None:
        lag = scenario.actuator
        if lag is None or not lag.lagged:
            raise ScenarioError(f"--controllers: {name} needs a plant with rotor lag "
                                f"(plant.actuator.time_constant)")
        options = dataclasses.replace(options, lag_compensation=Actuator(lag.time_constant, lag.gain))
    return dataclasses.replace(scenario, name=f"{scenario.name}-{name}", feedback=feedback,
                               controller=options)


def compare(scenario: Scenario, names: list[str], out_dir: pathlib.Path, *, force: bool = False):
    """Run each controller; return [(name, RunResult)] and write DIR/<scenario>-<name>.mcap."""
    from planquad.experiments.run import run_loaded

    variants = [variant(scenario, name) for name in names]   # refuse bad names before any work
    out_dir = pathlib.Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    return [(name, run_loaded(v, log_path=out_dir / f"{v.name}.mcap", overwrite=force, fly_unflyable=True))
            for name, v in zip(names, variants)]
