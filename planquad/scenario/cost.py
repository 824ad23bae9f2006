"""What a scenario costs, counted from its fields before anything is built, and the limits.

A scenario is untrusted (docs/reliability.md): a 2 KB file must not be able to ask
for gigabytes or hours before planquad refuses it. Each quantity here is counted from the
validated fields alone (no trajectory, filter or plant is built), compared with its limit,
and one over it is refused as `FILE:LINE: field: <value>, expected at most <limit>; <fix>`
(exit 2). docs/scenarios.md ("Limits") lists them with what they bound.
"""

from __future__ import annotations

import dataclasses
import math

from planquad.sim.turbulence_grid import CHUNK, MAX_POINTS

MIN_TIMESTEP = 1e-6            # s: a microsecond (also keeps every half step a normal float)
MAX_STEPS = 100_000_000        # physics steps: the pre-flight check streams 2 per step (~2.5 min here)
MAX_DISTURBANCES = 32          # entries of `disturbances:` (each is evaluated at every integrator stage)
MAX_ROTOR_LOSSES = 16          # rotor_loss events (each cuts the run's blocks)
MAX_DRYDEN_POINTS = MAX_POINTS  # grid points of every Dryden series of a run (or a sweep's shard) together
DRYDEN_POINT_BYTES = 16        # [u, w] float64 per grid point
MAX_DELAY_STEPS = 10_000       # physics steps a command may be in flight (controller.delay)
MAX_HORIZON_KNOTS = 100_000    # gain: finite_horizon's Riccati knots, all held (500 s: ~0.7 GB, ~8 s here)


@dataclasses.dataclass(frozen=True)
class Cost:
    """The counts a scenario's limits bound. dryden_points: the grid points its Dryden series
    hold at the end of the run, all together (16 bytes each)."""

    steps: int
    disturbances: int
    rotor_losses: int
    dryden_points: int
    delay_steps: int

    @property
    def check_points(self) -> int:
        """Reference evaluations of the pre-flight check: every half step."""
        return 2 * self.steps + 1


def dryden_points(duration: float, sample_time: float) -> int:
    """Grid points one Dryden series holds after `duration` s (grown in chunks of CHUNK)."""
    return (math.floor(duration / sample_time) + 2 + CHUNK - 1) // CHUNK * CHUNK


def estimate(spec) -> Cost:
    """The cost of a validated scenario (the `Fields` of planquad.scenario.schema.SCENARIO)
    whose steps have been checked (loader._check_steps)."""
    duration, h = spec["duration"], spec["timestep"]
    items = spec["disturbances"]
    return Cost(steps=round(duration / h), disturbances=len(items) + len((spec.get("wind") or {}).get("gusts", ())),
                rotor_losses=sum(item["type"] == "rotor_loss" for item in items),
                dryden_points=sum(dryden_points(duration, item["sample_time"])
                                  for item in items if item["type"] == "dryden") + _wind_points(spec, duration),
                delay_steps=math.ceil(spec["controller"]["delay"] / h - 1e-9))


def _wind_points(spec, duration: float) -> int:
    """The wind's turbulence in [u, w] grid points' worth of memory: its q_g series makes each
    point 3 values (Dryden) and von Kármán's sum holds the same 24 bytes a point."""
    turbulence = (spec.get("wind") or {}).get("turbulence")
    if turbulence is None:
        return 0
    return math.ceil(1.5 * dryden_points(duration, turbulence["sample_time"]))


def problems(spec) -> list[tuple[tuple, str]]:
    """(field path, message) for each limit the scenario exceeds, in the file's order."""
    cost, h = estimate(spec), spec["timestep"]
    found = []
    if cost.delay_steps > MAX_DELAY_STEPS:
        found.append((("controller", "delay"),
                      f"{spec['controller']['delay']:g} s is {cost.delay_steps:.3g} physics steps, expected at "
                      f"most {MAX_DELAY_STEPS} ({MAX_DELAY_STEPS * h:g} s at timestep {h:g} s); a command "
                      f"in flight that long is a different experiment"))
    if spec["controller"]["gain"] == "finite_horizon" and spec["controller"]["type"] == "tracking":
        from planquad.controllers.finite_horizon import SPACING

        knots = math.ceil(spec["duration"] / SPACING - 1e-9)
        if knots > MAX_HORIZON_KNOTS:
            found.append((("controller", "gain"),
                          f"finite_horizon over the run's {spec['duration']:g} s takes {knots} Riccati knots "
                          f"(every {SPACING:g} s, all held), expected at most {MAX_HORIZON_KNOTS} "
                          f"({MAX_HORIZON_KNOTS * SPACING:g} s); use gain: frozen for longer runs"))
    gusts = len((spec.get("wind") or {}).get("gusts", ()))
    if cost.disturbances > MAX_DISTURBANCES:
        # wind.gusts count with the disturbances (each is evaluated at every stage): blamed where they are
        blame = ("wind", "gusts") if gusts > len(spec["disturbances"]) else ("disturbances",)
        found.append((blame, f"{cost.disturbances} disturbances ({len(spec['disturbances'])} under disturbances:, "
                             f"{gusts} wind.gusts), expected at most {MAX_DISTURBANCES}; merge them (forces add: "
                             f"one wind, one random_force with the total std)" if gusts else
                      f"{cost.disturbances} disturbances, expected at most "
                      f"{MAX_DISTURBANCES}; merge them (forces add: one wind, one "
                      f"random_force with the total std)"))
    elif cost.rotor_losses > MAX_ROTOR_LOSSES:
        found.append((("disturbances",), f"{cost.rotor_losses} rotor_loss events, expected at most "
                                         f"{MAX_ROTOR_LOSSES}"))
    if cost.dryden_points > MAX_DRYDEN_POINTS:
        # the wind's turbulence blamed where it is, when it holds the most of the points
        wind_points = _wind_points(spec, spec["duration"])
        blame = ("wind", "turbulence", "sample_time") if 2 * wind_points > cost.dryden_points else ("disturbances",)
        found.append((blame, dryden_problem(cost.dryden_points, spec["duration"])))
    for i, item in enumerate(spec["disturbances"]):
        if item["type"] == "white_force" and item["hold"] is not None and item["hold"] < h * (1 - 1e-9):
            found.append((("disturbances", i, "hold"),
                          f"expected at least the timestep ({h:g} s: one draw per physics step at most), "
                          f"got {item['hold']!r}"))
    return found


def dryden_problem(points: int, duration: float, shard: int = 1) -> str:
    """The message for Dryden series over MAX_DRYDEN_POINTS (in a sweep, `shard` samples at once)."""
    where = f" for a shard of {shard} samples" if shard > 1 else ""
    fix = ("; lower --shard-size, " if shard > 1 else "; ") + "raise their sample_time, shorten the run or use fewer"
    return (f"the Dryden series{where} hold {points:.3g} grid points over the run's {duration:g} s "
            f"({points * DRYDEN_POINT_BYTES / 1e6:.3g} MB), expected at most {MAX_DRYDEN_POINTS} "
            f"({MAX_DRYDEN_POINTS * DRYDEN_POINT_BYTES / 1e6:.3g} MB){fix}")


def sweep_problem(scenario, shard_size: int) -> str | None:
    """Why a sweep's shard would hold too much (every sample of a shard has its own Dryden
    series), or None. `scenario`: a loaded Scenario."""
    from planquad.sim.turbulence import Dryden

    points = sum(dryden_points(scenario.duration, d.sample_time) for d in scenario.disturbances.items
                 if isinstance(d, Dryden))
    air = getattr(scenario.disturbances, "air", None)      # the wind's turbulence: its own per sample too
    points += sum(math.ceil(1.5 * dryden_points(scenario.duration, source.sample_time))
                  for source in (air.sources if air is not None else ()) if hasattr(source, "sample_time"))
    if points * shard_size > MAX_DRYDEN_POINTS:
        return dryden_problem(points * shard_size, scenario.duration, shard_size)
    return None
