"""The Scenario: one run fully specified, every default filled in, every value checked.

Built by planquad.scenario.loader from YAML (contract 1, docs/scenarios.md) and
edited only through planquad.scenario.overrides, so that its `text` always
describes it.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Callable, Mapping
from typing import Any

from planquad.controllers.tracking import Adaptation
from planquad.controllers.weights import LqrWeights
from planquad.reference.protocol import Trajectory
from planquad.scenario.sweep_spec import SweepSpec
from planquad.sim.disturbances import Disturbances
from planquad.vehicle.params import Actuator, Vehicle


@dataclasses.dataclass(frozen=True)
class ControllerOptions:
    """The controller beyond the paper's: all off by default (the paper's law).

    type "python": a user's law instead, built by `factory(scenario, **params)`
    (planquad.controllers.protocol); only `sampling` of the other options applies.
    """

    type: str = "tracking"             # tracking (the paper's law and its options) | python
    factory: str | None = None         # with type python: "package.module:name"
    params: dict = dataclasses.field(default_factory=dict)   # passed to the factory
    feedforward: str = "inversion"     # inversion | hover (no feedforward: hover thrust)
    gain: str = "frozen"               # frozen (paper) | finite_horizon | hover (one gain at hover)
    Qf: str = "zero"                   # finite horizon terminal weight: zero (Drake) | Q | are
    lag_compensation: Actuator | None = None   # the nominal lag the command inverts
    integral: tuple[float, float] | None = None   # LQI weights on ∫e_X, ∫e_Z; None: off
    adaptation: Adaptation | None = None         # thrust-channel MRAC; None: off
    sampling: str = "continuous"       # continuous (at every integrator stage) | step (held over each step)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One run, fully specified: every default filled in, every value checked."""

    name: str
    description: str
    duration: float               # s
    timestep: float               # s, physics step; duration is a whole multiple of it
    integrator: str               # RK4 | Euler | implicit | implicitfast
    trajectory: Trajectory
    model: Vehicle                # what the controller believes
    plant: Vehicle                # what is simulated
    actuator: Actuator | None     # the plant's rotor lag; None = ideal thrust
    feedback: str                 # none | lqr
    weights: LqrWeights
    gain_spacing: float           # s between gain-schedule knots
    initial_state: tuple[float, ...] | None  # shape (6,); None = on the reference
    abort_position_error: float   # m
    log: pathlib.Path
    # Where it came from: not part of what is flown (two scenarios that fly alike are equal).
    source: str = dataclasses.field(compare=False)   # the file name used in messages
    text: str = dataclasses.field(repr=False, compare=False)   # the YAML exactly as given
    path: pathlib.Path | None = dataclasses.field(default=None, compare=False)   # files it names are
    #                                             relative to its folder
    model_file: pathlib.Path | None = None       # the MJCF to fly instead of the shipped one
    controller: ControllerOptions = ControllerOptions()   # the options beyond the paper's law
    disturbances: Disturbances = Disturbances()
    sweep: SweepSpec | None = None              # Monte Carlo / grid sweep (planquad sweep)
    defaults: Vehicle | None = dataclasses.field(default=None, repr=False, compare=False)   # the MJCF's
    #                                             vehicle the text's omitted model fields took
    reader: Callable | None = dataclasses.field(default=None, repr=False, compare=False)   # the loader's
    #                                             scenario_from_data: how its variants are read

    def with_overrides(self, overrides: Mapping[str, Any], **options) -> "Scenario":
        """This scenario with fields set by path, e.g. {"plant.mass": 0.6, "controller.Q[0]": 20},
        validated as a file would be (planquad.scenario.overrides.with_overrides)."""
        from planquad.scenario.overrides import with_overrides

        return with_overrides(self, overrides, **options)

    def replace(self, **fields: Any) -> "Scenario":
        """This scenario with top-level fields replaced as a file writes them, e.g.
        replace(duration=5.0, plant={"mass": 0.6}) (a whole block is replaced)."""
        return self.with_overrides(fields)

    def to_yaml(self) -> str:
        """The scenario as YAML text: parse_scenario(s.to_yaml(), base_dir=its folder) equals s."""
        return self.text

    @property
    def n_steps(self) -> int:
        return round(self.duration / self.timestep)
