"""The Scenario: one run fully specified, every default filled in, every value checked.

Built by planquad.scenario.loader from YAML (contract 1, docs/scenarios.md) and
edited only through planquad.scenario.overrides, so that its `text` always
describes it.
"""

from __future__ import annotations

import dataclasses
import pathlib
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

from planquad.avionics.estimator import EstimatorOptions
from planquad.avionics.sensors import Sensors
from planquad.controllers.tracking import Adaptation
from planquad.controllers.weights import LqrWeights
from planquad.factories import NO_TRUST, Trust
from planquad.reference.protocol import Trajectory
from planquad.sim.disturbances import Disturbances
from planquad.vehicle.drag import RotorDrag
from planquad.vehicle.motor import Motor
from planquad.vehicle.params import Actuator, Vehicle

if TYPE_CHECKING:    # annotations only: a run without a flight computer, an MPC or a sweep never loads them
    from planquad.avionics.flight_computer import FlightComputerOptions
    from planquad.controllers.mpc_options import MpcOptions
    from planquad.scenario.sweep_spec import SweepSpec


class _Text:
    """Scenario.text: the YAML as given, or, for a variant (planquad.scenario.overrides), a thunk
    that writes it on first read (a sweep sample's text is rarely read: writing it cost half of
    building the sample). Either way the same text; once written it is kept."""

    def __get__(self, scenario, owner=None):
        if scenario is None:
            return self
        text = scenario.__dict__["_text"]
        if not isinstance(text, str):
            text = scenario.__dict__["_text"] = text()
        return text

    def __set__(self, scenario, text) -> None:
        if text is self:
            raise TypeError("Scenario() missing its text (the YAML it was read from)")
        scenario.__dict__["_text"] = text


@dataclasses.dataclass(frozen=True)
class ControllerOptions:
    """The controller beyond the paper's: all off by default (the paper's law).

    type "python": a user's law instead, built by `factory(scenario, **params)`
    (planquad.controllers.protocol); type "object": a user's law given as an object in
    Python (the Scenario's `objects["controller"]`, planquad.scenario.objects). For both,
    only `sampling`, `rate` and `delay` of the other options apply.
    """

    type: str = "tracking"             # tracking (the paper's law and its options) | python | object
    factory: str | None = None         # with type python: "package.module:name"
    params: dict = dataclasses.field(default_factory=dict)   # passed to the factory
    feedforward: str = "inversion"     # inversion | hover (no feedforward: hover thrust) | drag_aware
    drag: RotorDrag | None = None      # with drag_aware: the rotor drag it inverts (from aerodynamics:)
    gain: str = "frozen"               # frozen (paper) | finite_horizon | hover (one gain at hover) | discrete
    Qf: str = "zero"                   # finite horizon terminal weight: zero (Drake) | Q | are
    lag_compensation: Actuator | Motor | None = None   # the nominal lag (or motors) the command inverts
    integral: tuple[float, float] | None = None   # LQI weights on ∫e_X, ∫e_Z; None: off
    adaptation: Adaptation | None = None         # thrust-channel MRAC; None: off
    sampling: str = "continuous"       # continuous (at every integrator stage) | step (held over each step)
    rate: float | None = None          # Hz, the flight computer's control rate; None: every physics step
    delay: float = 0.0                 # s from a measurement to its command acting (whole physics steps)
    mpc: MpcOptions | None = None      # with feedback: mpc, its horizon and limits (planquad.controllers.mpc)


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
    actuator: Actuator | Motor | None   # the plant's rotor lag, or motors with a speed; None = ideal thrust
    feedback: str                 # none | lqr | mpc
    weights: LqrWeights           # as given, or derived (planquad.controllers.bryson)
    gain_spacing: float           # s between gain-schedule knots
    initial_state: tuple[float, ...] | None  # shape (6,); None = on the reference
    abort_position_error: float   # m
    log: pathlib.Path
    # Where it came from: not part of what is flown (two scenarios that fly alike are equal).
    source: str = dataclasses.field(compare=False)   # the file name used in messages
    text: str = dataclasses.field(default=_Text(), repr=False, compare=False)   # the YAML exactly as
    #                                             given (required; a variant's is written when first read)
    path: pathlib.Path | None = dataclasses.field(default=None, compare=False)   # files it names are
    #                                             relative to its folder
    model_file: pathlib.Path | None = None       # the MJCF to fly instead of the shipped one
    controller: ControllerOptions = ControllerOptions()   # the options beyond the paper's law
    disturbances: Disturbances = Disturbances()
    derived_weights: object | None = dataclasses.field(default=None, compare=False)   # how Q/R were
    #                                             derived (a DerivedWeights), None: both given
    sensors: Sensors = Sensors()                 # what the flight computer measures; none: the truth
    estimator: EstimatorOptions | None = None    # the filter between sensors and law; None: none
    sweep: SweepSpec | None = None              # Monte Carlo / grid sweep (planquad sweep)
    # Which column of mujoco.batch's warning (S, mjNWARNING, 2: lastinfo, number) the sampled engine
    # reads as "warned": 1 the count; 0 lastinfo, as planquad 0.7.0 and earlier read it (set for
    # their logs, planquad.version.BEFORE_WARNING_COUNT; docs/reliability.md)
    warning_field: int = 1
    defaults: Vehicle | None = dataclasses.field(default=None, repr=False, compare=False)   # the MJCF's
    #                                             vehicle the text's omitted model fields took
    reader: Callable | None = dataclasses.field(default=None, repr=False, compare=False)   # the loader's
    #                                             scenario_from_data: how its variants are read
    trust: Trust = dataclasses.field(default=NO_TRUST, repr=False, compare=False)   # the modules its
    #                                             reader consented to import (planquad.factories)
    lines: Mapping[tuple, int] | None = dataclasses.field(default=None, repr=False, compare=False)   # field
    #     path -> line of `text` as the file gave it (None: a variant's text, which no file holds)
    objects: Mapping[str, Any] = dataclasses.field(default_factory=dict, repr=False,
                                                   compare=False)   # "trajectory", "controller": the
    #     user's Python objects its text records (planquad.scenario.objects); equal by identity, never ==

    def with_overrides(self, overrides: Mapping[str, Any], **options) -> "Scenario":
        """This scenario with fields set by path, e.g. {"plant.mass": 0.6, "controller.Q[0]": 20},
        validated as a file would be (planquad.scenario.overrides.with_overrides)."""
        from planquad.scenario.overrides import with_overrides

        return with_overrides(self, overrides, **options)

    def replace(self, **fields: Any) -> "Scenario":
        """This scenario with top-level fields replaced as a file writes them, e.g.
        replace(duration=5.0, plant={"mass": 0.6}) (a whole block is replaced), or by your own
        objects: replace(trajectory=MyReference(), controller=MyLaw(s)) (any object of the
        Trajectory or Controller protocol; the controller keeps the block's sampling, rate and
        delay). planquad.scenario.objects says what the text records of an object."""
        return self.with_overrides(fields)

    def to_yaml(self) -> str:
        """The scenario as YAML text: parse_scenario(s.to_yaml(), base_dir=its folder) equals s."""
        return self.text

    @property
    def flight_computer(self) -> FlightComputerOptions | None:
        """The flight computer the law runs on (planquad.avionics), or None: the law sees the truth
        at every step (or stage) with no delay."""
        c = self.controller
        if c.rate is None and c.delay == 0 and not self.sensors and self.estimator is None \
                and c.gain != "discrete" and c.mpc is None:
            return None
        from planquad.avionics.flight_computer import FlightComputerOptions

        divisor = 1 if c.rate is None else round(1.0 / (self.timestep * c.rate))
        return FlightComputerOptions(divisor=divisor, delay_steps=round(c.delay / self.timestep),
                                     estimator=self.estimator)

    @property
    def n_steps(self) -> int:
        return round(self.duration / self.timestep)

    def where(self, *path: str | int) -> str:
        """"FILE:LINE" of a field (or of the nearest block that holds it) where the scenario's text
        is its file's; "FILE" for a variant (its text was written by planquad, not by you)."""
        lines = self.lines or {}
        while path and path not in lines:
            path = path[:-1]
        line = lines.get(path) if path else None
        return f"{self.source}:{line}" if line else self.source
