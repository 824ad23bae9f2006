"""The `sweep:` block: which scenario fields vary, how (seeded distributions or a grid), how many.

The model of the block only; planquad.experiments.sweep flies it.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from planquad.errors import ScenarioError
from planquad.scenario.overrides import parse_path

# A sweep may vary any numeric field of the scenario by its path; these physical ones must be > 0
# (a drawn sample that is not is refused with advice to narrow the distribution).
PLANT_FIELDS = ("plant.mass", "plant.gravity", "plant.inertia", "plant.arm",
                "plant.actuator.time_constant", "plant.actuator.gain", "plant.actuator.thrust_max",
                "plant.actuator.thrust_coefficient", "plant.actuator.speed_max", "plant.actuator.acceleration_max")
SEED_FIELD = "disturbances.seed"       # the seed of every seeded disturbance and sensor channel
FIELDS = PLANT_FIELDS + (SEED_FIELD,)
DISTRIBUTIONS = ("uniform", "normal", "loguniform", "integers")
MAX_SAMPLES = 1_000_000

@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """samples drawn from `vary` ({field: (distribution, a, b)}), or the `grid` product."""

    samples: int = 0
    seed: int = 0
    vary: tuple[tuple[str, str, float, float], ...] = ()
    grid: tuple[tuple[str, tuple[float, ...]], ...] = ()

    def __post_init__(self):
        for field, kind, a, b in self.vary:
            _check_field(field)
            if kind not in DISTRIBUTIONS:
                raise ScenarioError(f"sweep.vary.{field}: expected one of {', '.join(DISTRIBUTIONS)}, "
                                    f"got {kind!r}")
            if kind in ("uniform", "loguniform") and not a < b:
                raise ScenarioError(f"sweep.vary.{field}: expected low < high, got [{a}, {b}]")
            if kind == "integers" and not (a == int(a) and b == int(b) and a <= b):
                raise ScenarioError(f"sweep.vary.{field}: integers needs whole numbers low <= high, "
                                    f"got [{a}, {b}]")
            if kind == "uniform" and not math.isfinite(float(b) - float(a)):
                # numpy draws a + (b - a) u: a range beyond the largest float is an OverflowError
                raise ScenarioError(f"sweep.vary.{field}: expected high - low within the float range "
                                    f"(±1.8e308), got [{a}, {b}]")
            if kind == "integers" and not -2**53 <= int(a) <= int(b) <= 2**53:
                # numpy draws 64-bit integers (a bound beyond them is a ValueError) and the sample
                # table holds floats: beyond 2^53 a drawn seed would round to another one
                raise ScenarioError(f"sweep.vary.{field}: integers needs bounds within ±2^53 "
                                    f"(9007199254740992, whole numbers a float holds exactly), got [{a}, {b}]")
            if kind == "loguniform" and a <= 0:
                raise ScenarioError(f"sweep.vary.{field}: loguniform needs low > 0, got {a}")
            if kind == "normal" and not b > 0:
                raise ScenarioError(f"sweep.vary.{field}: expected a standard deviation > 0, got {b}")
            if is_seed_path(field) and kind != "integers":
                raise ScenarioError(f"sweep.vary.{field}: a seed takes {{integers: [low, high]}}")
        for field, values in self.grid:
            _check_field(field)
            if not values:
                raise ScenarioError(f"sweep.grid.{field}: expected at least one value")
        if self.vary and self.grid:
            raise ScenarioError("sweep: give either samples and vary, or a grid, not both")
        cells = math.prod(len(values) for _, values in self.grid)
        if cells > MAX_SAMPLES:      # counted before anything the size of the product is built
            raise ScenarioError(f"sweep.grid: {cells:.3g} combinations, expected at most {MAX_SAMPLES}")
        if not 0 <= self.samples <= MAX_SAMPLES or (self.vary and self.samples < 1):
            raise ScenarioError(f"sweep.samples: expected 1..{MAX_SAMPLES}, got {self.samples}")
        if not self.vary and not self.grid:
            raise ScenarioError("sweep: nothing varies; give `vary:` (fields and their distributions) "
                                "or `grid:` (fields and their values)")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**63):
            raise ScenarioError(f"sweep.seed: expected a whole number >= 0, got {self.seed!r}")

    @property
    def fields(self) -> list[str]:
        return [f for f, *_ in self.vary] if self.vary else [f for f, _ in self.grid]

    def draw(self) -> np.ndarray:
        """The samples' values, shape (S, len(fields)); the same spec gives the same array."""
        if self.grid:
            return np.array(list(itertools.product(*(values for _, values in self.grid))), dtype=float)
        rng = np.random.default_rng(self.seed)
        columns = []
        for _, kind, a, b in self.vary:     # field order fixes the stream: reproducible
            if kind == "uniform":
                columns.append(rng.uniform(a, b, self.samples))
            elif kind == "normal":
                columns.append(rng.normal(a, b, self.samples))
            elif kind == "integers":
                columns.append(rng.integers(int(a), int(b), self.samples, endpoint=True).astype(float))
            else:
                columns.append(np.exp(rng.uniform(math.log(a), math.log(b), self.samples)))
        return np.stack(columns, axis=1)


def is_seed_path(field: str) -> bool:
    """disturbances.seed, or a path to one seed (wind.turbulence.seed, sensors.rate.seed, ...):
    the sample's value goes in as a whole number, as the schema's seeds take."""
    return field == SEED_FIELD or field.rsplit(".", 1)[-1] == "seed"


def _check_field(field: str) -> None:
    """Any scenario field by path (planquad.scenario.overrides), or every seeded disturbance's seed:
    whether the field exists and takes a number is checked on the samples, by the schema."""
    if field != SEED_FIELD:
        parse_path(field)


# The units of the fields a sweep varies, by the path's last names (the scenario's own units:
# SI unless the scenario is in the paper's normalised ones).
FIELD_UNITS = (("mass", "kg"), ("gravity", "m/s²"), ("inertia", "kg m²"), ("arm", "m"),
               ("time_constant", "s"), ("thrust_max", "N"), ("thrust_min", "N"), ("rate", "Hz"),
               ("delay", "s"), ("period", "s"), ("radius", "m"), ("width", "m"), ("height", "m"),
               ("duration", "s"), ("timestep", "s"), ("gain_spacing", "s"), ("force", "N"), ("std", ""),
               ("seed", ""), ("fraction", ""), ("gain", ""))


def field_label(path: str) -> str:
    """An axis label for a swept field: "plant.mass [kg]" (no unit where there is none)."""
    last = path.split(".")[-1].split("[")[0]
    unit = dict(FIELD_UNITS).get(last)
    if path.startswith("sensors.") and last in ("std", "bias"):
        unit = "the state's units"
    return f"{path} [{unit}]" if unit else path
