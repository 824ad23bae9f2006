"""`planquad compare`: several controllers on the same plant and reference, one table.

Each controller is the scenario with its controller fields replaced; each run
writes its own log, and the figures overlay them.
"""

from __future__ import annotations

import dataclasses
import pathlib

from planquad.controller import Adaptation
from planquad.errors import OutputError, ScenarioError
from planquad.params import Actuator
from planquad.scenario import ControllerOptions, Scenario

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
    from planquad.run import run_loaded

    variants = [variant(scenario, name) for name in names]   # refuse bad names before any work
    out_dir = pathlib.Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    return [(name, run_loaded(v, log_path=out_dir / f"{v.name}.mcap", overwrite=force, fly_unflyable=True))
            for name, v in zip(names, variants)]


def format_table(results) -> str:
    header = (f"  {'controller':16}{'RMS X':>9}{'RMS Z':>9}{'max X':>9}{'max Z':>9}{'max |e_p|':>10}"
              f"{'peak F':>8}{'sat.':>6}{'min k+':>9}  outcome")
    lines = ["planquad compare (errors in m, thrust in N, k+ = eq. 40's margin)", header]
    for name, result in results:
        s = result.summary
        e = s["error"]
        margin = s.get("lyapunov_margin")
        kappa = f"{margin['kappa_plus_min']:9.3g}" if margin else f"{'-':>9}"
        lines.append(f"  {name:16}{e['X']['rms']:9.4f}{e['Z']['rms']:9.4f}{e['X']['max_abs']:9.4f}"
                     f"{e['Z']['max_abs']:9.4f}{e['max_position_error']:10.4f}{e['peak_thrust']:8.3f}"
                     f"{e['saturated_steps']:6d}{kappa}  {s['outcome']}")
    return "\n".join(lines)
