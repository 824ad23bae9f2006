"""A controller chosen by the caller: a preset's name, a factory "module:name", or an object.

The one place that turns what `fly`, `compare`, `sweep` and the command line accept as
a controller into a variant of the scenario (planquad.scenario.overrides: the variant's
text is what its log attaches, so every log verifies or says why it cannot). A preset
keeps the scenario's weights, gain spacing and flight computer; a factory or an object
replaces the law and keeps the flight computer (sampling, rate, delay).
"""

from __future__ import annotations

from planquad.errors import ScenarioError
from planquad.scenario.model import Scenario
from planquad.vehicle.motor import Motor

# The controller fields a preset sets; the scenario's others (Q, R, gain_spacing, sampling) stay.
OPTION_FIELDS = ("feedback", "feedforward", "gain", "Qf", "lag_compensation", "integral", "adaptation",
                 "horizon", "thrust_rate_limit", "attitude_limit", "solver",
                 "type", "factory", "params", "class", "class_sha256", "description")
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
    "mpc": ({"feedback": "mpc"},
            "linear time-varying MPC along the inversion, rotor limits as constraints (at the scenario's "
            "controller.rate, else 100 Hz)"),
}
MPC_RATE = 100.0     # Hz: the mpc preset's rate where the scenario gives none
# A user's law keeps these of the block it replaces: they are the flight computer's, not the law's.
FLIGHT_COMPUTER = ("sampling", "rate", "delay")


def with_controller(scenario: Scenario, choice, *, name: str | None = None) -> Scenario:
    """The scenario flown by `choice`: a preset name (CONTROLLERS), a factory "package.module:name"
    (yours: named here, so trusted), or an object of the Controller protocol (its text records
    it: planquad.scenario.objects). name: the variant's name (None: the scenario's)."""
    from planquad.factories import is_factory_path
    from planquad.scenario.objects import is_object
    from planquad.scenario.overrides import document, with_overrides

    base = document(scenario).get("controller") or {}
    kept = {k: v for k, v in base.items() if k in FLIGHT_COMPUTER} if isinstance(base, dict) else {}
    renamed = {} if name is None else {"name": name}
    if is_object(choice):
        if not callable(choice):
            raise ScenarioError(f"controller: expected a preset name, a factory 'package.module:name' or "
                                f"an object controller(t, x, z, reference), got {type(choice).__name__}")
        return with_overrides(scenario, {**renamed, "controller": choice})
    if not isinstance(choice, str):
        raise ScenarioError(f"controller: expected a preset name ({', '.join(CONTROLLERS)}), a factory "
                            f"'package.module:name' or a Controller object, got {type(choice).__name__}")
    if is_factory_path(choice):
        block = {"type": "python", "factory": choice, **kept}
        return with_overrides(scenario, {**renamed, "controller": block},
                              source=f"{scenario.source} (controller {choice})")
    if choice not in CONTROLLERS:
        raise ScenarioError(f"controller: unknown controller {choice!r} (expected one of: "
                            f"{', '.join(CONTROLLERS)}, a factory 'package.module:name', or a Controller "
                            f"object)")
    options, _ = CONTROLLERS[choice]
    if options.get("feedback") == "mpc" and not (isinstance(base, dict) and base.get("rate") is not None):
        options = {**options, "rate": MPC_RATE}       # the MPC solves at a flight computer's rate
    if options.get("lag_compensation") and (scenario.actuator is None or not (
            scenario.actuator.lagged or isinstance(scenario.actuator, Motor))):
        raise ScenarioError(f"controller: {choice} needs a plant with rotor lag "
                            f"(plant.actuator.time_constant)")
    if isinstance(base, dict) and base.get("type") in ("python", "object"):   # a preset replaces a user's
        base = kept                                                          # law entirely
    kept_options = {k: v for k, v in base.items() if k not in OPTION_FIELDS}
    return with_overrides(scenario, {**renamed, "controller": {**kept_options, **options}},
                          source=f"{scenario.source} (controller {choice})")


def variant(scenario: Scenario, choice: str, *, name: str | None = None) -> Scenario:
    """The scenario flown by controller `choice` (a preset or a factory, as with_controller),
    named <scenario>-<name> (name: the choice), for `compare` and `--controllers`."""
    label = (name or choice).replace(":", "-").replace("/", "-")    # a file name (logs/<name>.mcap)
    try:
        return with_controller(scenario, choice, name=f"{scenario.name}-{label}")
    except ScenarioError as error:     # the command line's word for the choice
        message = str(error)
        raise ScenarioError(message.replace("controller: ", "--controllers: ", 1)
                            if message.startswith("controller: ") else message) from None
