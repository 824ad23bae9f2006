"""Warnings before a pretty summary hides a bad run: chattering, saturation, a design faster
than the rotors, normalised units beside physical limits.

Each is one line naming the figure, the threshold and the fix; the run's summary records
them (`warnings`), `run` and `compare` print them, `check` reports the design's figures.
"""

from __future__ import annotations

from planquad.sim.watch import ReversalCounter

REVERSALS_PER_SECOND = 10.0     # a rotor command turning back more often than this chatters
HYSTERESIS = 0.05               # ... by more than this fraction of the nominal hover thrust per rotor
SATURATED_FRACTION = 0.01       # of the steps
STANDARD_GRAVITY = 9.81         # m/s²
NEGATIVE_THRUST = "negative rotor thrust commanded"   # the warning's start (planquad 0.5.0 on)
GRAVITY_TOLERANCE = 0.1


def command_watch(scenario) -> ReversalCounter:
    """The reversal counter of a run of `scenario` (hysteresis 5 % of the nominal hover thrust per rotor)."""
    return ReversalCounter(HYSTERESIS * scenario.model.mass * scenario.model.gravity / 2)


def design_bandwidth(scenario) -> float | None:
    """rad/s, the fastest closed-loop pole of the built-in LQR at hover with the scenario's
    weights (None: no feedback, or a user's controller)."""
    if scenario.controller.type != "tracking" or scenario.feedback != "lqr":
        return None
    from planquad.controllers.bryson import fastest_pole

    return fastest_pole(scenario.model, scenario.weights.Q_matrix, scenario.weights.R_matrix)


def design_warnings(scenario) -> list[str]:
    """What the scenario's design says before flying: bandwidth against the rotor lag, units."""
    found = []
    lag = scenario.actuator.time_constant if scenario.actuator is not None else None
    bandwidth = design_bandwidth(scenario)
    if bandwidth is not None and lag and bandwidth > 1.0 / lag:
        found.append(f"the design's closed-loop bandwidth {bandwidth:.4g} rad/s exceeds the rotors' "
                     f"1/T1 = {1 / lag:.4g} rad/s: expect chattering; leave Q and R out (Bryson's "
                     f"weights fit the vehicle) or raise R (docs/controllers.md, choosing weights)")
    limited = scenario.actuator is not None and scenario.actuator.thrust_max is not None
    for which, vehicle in (("model", scenario.model), ("plant", scenario.plant)):
        if limited and abs(vehicle.gravity - STANDARD_GRAVITY) > GRAVITY_TOLERANCE:
            found.append(f"{which}.gravity = {vehicle.gravity:g} with rotor limits in newtons "
                         f"(thrust_max {scenario.actuator.thrust_max:g}): the units look normalised "
                         f"(the default vehicle's g is 1); set {which}.gravity: 9.81 for SI units")
            break
    return found


def run_warnings(scenario, watch: ReversalCounter | None, error: dict) -> list[str]:
    """What the flight showed: chattering commands, negative thrust commands on rotors without
    limits (MuJoCo applies them: a rotor that pulls), saturation on more than 1 % of the steps."""
    if watch is None or not watch.steps:
        return []
    found, steps = [], watch.steps
    rate = watch.per_second(scenario.timestep)
    if rate > REVERSALS_PER_SECOND:
        found.append(f"the rotor commands chatter: {rate:.4g} reversals per second (each by more "
                     f"than {HYSTERESIS:.0%} of hover thrust; threshold {REVERSALS_PER_SECOND:g}/s)")
    limited = scenario.actuator is not None and scenario.actuator.thrust_max is not None
    if not limited and watch.negative.any():
        rotors = "; ".join(f"rotor {r + 1} on {int(watch.negative[r])} of {steps} steps, down to "
                           f"{float(watch.lowest[r]):.4g} N" for r in range(2) if watch.negative[r])
        found.append(f"{NEGATIVE_THRUST} ({rotors}), which these unlimited rotors applied; real rotors cannot "
                     f"pull: give plant.actuator.thrust_max (commands are then clamped to [thrust_min, "
                     f"thrust_max]) or fly a reference or law that needs less")
    saturated = error.get("saturated_steps", 0)
    if saturated > SATURATED_FRACTION * steps:
        found.append(f"a rotor saturated on {saturated} of {steps} steps ({saturated / steps:.1%}, "
                     f"threshold {SATURATED_FRACTION:.0%}): the command asked for more than the rotors give")
    return found
