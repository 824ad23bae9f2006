"""`planquad compare`: several controllers on the same plant and reference, one table.

Each controller is the scenario with its controller options replaced by a preset
(planquad.scenario.overrides: the variant's text is what its log attaches, so every
log verifies); the weights, gain spacing and sampling stay the scenario's. Each run
writes its own log, and the figures overlay them.
"""

from __future__ import annotations

import pathlib

from planquad.errors import OutputError, ScenarioError
from planquad.scenario.model import Scenario

# The controller fields a preset sets; the scenario's others (Q, R, gain_spacing, sampling) stay.
OPTION_FIELDS = ("feedback", "feedforward", "gain", "Qf", "lag_compensation", "integral", "adaptation",
                 "type", "factory", "params")
# name: (the `controller:` options, as a scenario file writes them; what it is)
CONTROLLERS = {
    "paper": ({}, "inversion feedforward + frozen-time LQR (eq. 43)"),
    "ff_only": ({"feedback": "none"}, "inversion feedforward alone"),
    "hover_lqr": ({"feedforward": "hover", "gain": "hover"},
                  "textbook baseline: LQR about hover, no feedforward"),
    "finite_horizon": ({"gain": "finite_horizon", "Qf": "are"},
                       "feedforward + finite-horizon TVLQR (Qf = ARE at the horizon)"),
    "lag_compensated": ({"lag_compensation": True},
                        "the paper's law with the rotor lag inverted in the command"),
    "integral": ({"integral": True},
                 "the paper's law with integral action (LQI) on the X and Z errors, anti-windup"),
    "adaptive": ({"adaptation": True},
                 "the paper's law with adaptive thrust and torque scales and gravity offset"),
}


def variant(scenario: Scenario, choice: str, *, name: str | None = None) -> Scenario:
    """The scenario flown by controller `choice`, named <scenario>-<name> (name: the choice):
    a preset (CONTROLLERS), or a user's controller by its factory "package.module:name"
    (controller: {type: python, factory}: the variant's log rebuilds it on replay)."""
    from planquad.factories import is_factory_path
    from planquad.scenario.overrides import document, with_overrides

    label = (name or choice).replace(":", "-").replace("/", "-")    # a file name (logs/<name>.mcap)
    if is_factory_path(choice):
        block = {"type": "python", "factory": choice, "sampling": scenario.controller.sampling}
        return with_overrides(scenario, {"name": f"{scenario.name}-{label}", "controller": block},
                              source=f"{scenario.source} (controller {choice})")
    if choice not in CONTROLLERS:
        raise ScenarioError(f"--controllers: unknown controller {choice!r} (expected some of: "
                            f"{', '.join(CONTROLLERS)}, or a factory 'package.module:name')")
    options, _ = CONTROLLERS[choice]
    if options.get("lag_compensation") and (scenario.actuator is None or not scenario.actuator.lagged):
        raise ScenarioError(f"--controllers: {choice} needs a plant with rotor lag "
                            f"(plant.actuator.time_constant)")
    base = document(scenario).get("controller") or {}
    if base.get("type") == "python":     # a preset replaces a user's controller entirely
        base = {"sampling": base["sampling"]} if "sampling" in base else {}
    kept = {k: v for k, v in base.items() if k not in OPTION_FIELDS}
    return with_overrides(scenario, {"name": f"{scenario.name}-{label}", "controller": {**kept, **options}},
                          source=f"{scenario.source} (controller {choice})")


def compare(scenario: Scenario, names: list[str], out_dir: pathlib.Path, *, force: bool = False):
    """Run each controller; return [(name, RunResult)] and write DIR/<scenario>-<name>.mcap."""
    from planquad.experiments import signals
    from planquad.experiments.run import run_loaded

    variants = [variant(scenario, name) for name in names]   # refuse bad names before any work
    out_dir = pathlib.Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"{out_dir}: exists and is not a folder")
    logs = [out_dir / f"{v.name}.mcap" for v in variants]
    existing = [path for path in logs if path.exists() or path.is_symlink()]
    if existing and not force:     # before any flight, not after the first controllers flew
        raise OutputError(f"{existing[0]}: log exists (an earlier compare into {out_dir}); pass --force to "
                          f"overwrite, or another -o DIR")
    out_dir.mkdir(parents=True, exist_ok=True)
    results = []
    signalled = signals.since()
    for name, v, log in zip(names, variants, logs):
        result = run_loaded(v, log_path=log, overwrite=force, fly_unflyable=True)
        results.append((name, result))
        if result.outcome.status == "interrupted" or signalled():   # one signal stops the whole comparison
            break
    return results
