"""Scenario files: YAML text -> a validated, frozen `Scenario`.

Every problem becomes one `ScenarioError` line, `FILE:LINE: field.path: expected ...,
got ...`, with LINE taken from the YAML node marks.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import re
from typing import Annotated, Any, Literal

import pydantic
import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PlainValidator
from pydantic_core import PydanticCustomError

from planquad.controllers.tracking import Adaptation
from planquad.controllers.weights import LqrWeights
from planquad.errors import ScenarioError
from planquad.reference.shapes import Circle, FigureEight, Hover
from planquad.reference.waypoints import MinimumSnap, RestToRest, from_csv
from planquad.scenario.model import ControllerOptions, Scenario
from planquad.scenario.sweep_spec import SweepSpec
from planquad.sim.disturbances import Disturbances, Gust, RandomForce, RotorLoss, SensorNoise, Wind
from planquad.vehicle.params import Actuator, Vehicle

MAX_STEPS = 10**9
_TRAJECTORIES = {"hover": Hover, "circle": Circle, "figure_eight": FigureEight}
TRAJECTORY_TYPES = (*_TRAJECTORIES, "waypoints", "rest_to_rest", "csv")


# --- Field types. Each refuses with its own "expected ..." phrase, so that a string
# where a number belongs reads "expected a number > 0, got '1.0'", not pydantic's prose.

def _expected(what: str) -> PydanticCustomError:
    return PydanticCustomError("expected", "expected {expected}", {"expected": what})


def _number(what: str, ok) -> Any:
    def check(value):
        # bool is an int subclass (and YAML 1.1 reads `yes` as one): not a number here.
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            try:
                number = float(value)
            except OverflowError:   # an int too large for a float
                number = math.inf
            if math.isfinite(number) and ok(number):
                return number
        raise _expected(what)
    return Annotated[float, PlainValidator(check)]


def _numbers(count: int, item: Any, what: str) -> Any:
    def check(value):
        if isinstance(value, list) and len(value) == count:
            return value
        raise _expected(f"a list of {count} {what}")
    return Annotated[tuple[item, ...], BeforeValidator(check)]


def _string(what: str, ok=lambda s: True) -> Any:
    def check(value):
        if isinstance(value, str) and ok(value):
            return value
        raise _expected(what)
    return Annotated[str, PlainValidator(check)]


def _one_of(*choices: str) -> Any:
    return _string("one of: " + ", ".join(choices), lambda s: s in choices)


def _initial_state(value):
    if value == "reference":
        return None
    if isinstance(value, list) and len(value) == 6:
        return value
    raise _expected("'reference' or a list of 6 numbers")


_Number = _number("a number", lambda v: True)
_Positive = _number("a number > 0", lambda v: v > 0)
_NonNegative = _number("a number >= 0", lambda v: v >= 0)
_Pair = _numbers(2, _Number, "numbers")
# The name becomes a file name (logs/<name>.mcap): keep it one plain word.
_Name = _string("a name (no spaces or slashes)", lambda s: re.fullmatch(r"[^/\\\s]+", s))


class _Block(BaseModel):
    """A YAML mapping: refuses non-mappings and unknown keys, naming the known ones."""

    model_config = ConfigDict(extra="forbid")

    @pydantic.model_validator(mode="before")
    @classmethod
    def _known_fields(cls, data):
        known = ", ".join(cls.model_fields)
        if not isinstance(data, dict):
            raise _expected(f"a mapping of: {known}")
        for key in data:
            if key not in cls.model_fields:
                raise PydanticCustomError("unknown_field", "unknown field",
                                          {"field": key, "known": known})
        return data


# Fields that default to None are filled after validation from a fallback (the MJCF
# vehicle, the model, a trajectory dataclass's own defaults), so no number is repeated here.

class _HoverSpec(_Block):
    type: Literal["hover"]
    position: _Pair = None


class _CircleSpec(_Block):
    type: Literal["circle"]
    radius: _Positive = None
    period: _Positive = None
    center: _Pair = None
    phase: _Number = None


class _FigureEightSpec(_Block):
    type: Literal["figure_eight"]
    width: _Positive = None
    height: _Positive = None
    period: _Positive = None
    center: _Pair = None


def _points(value):
    if isinstance(value, list) and len(value) >= 2:
        return value
    raise _expected("a list of at least 2 [X, Z] points")


def _times(value):
    if isinstance(value, list) and len(value) >= 2:
        return value
    raise _expected("a list of at least 2 times")


def _boolean(value):
    if isinstance(value, bool):
        return value
    raise _expected("true or false")


_Bool = Annotated[bool, PlainValidator(_boolean)]


class _WaypointsSpec(_Block):
    type: Literal["waypoints"]
    points: Annotated[tuple[_Pair, ...], BeforeValidator(_points)]
    times: Annotated[tuple[_Number, ...], BeforeValidator(_times)] = None
    max_speed: _Positive = None
    max_acceleration: _Positive = None
    hold_end: _Bool = False


class _RestToRestSpec(_Block):
    type: Literal["rest_to_rest"]
    start: _Pair
    end: _Pair
    duration: _Positive
    hold_end: _Bool = False


class _CsvSpec(_Block):
    type: Literal["csv"]
    file: _string("a file path", bool)
    hold_end: _Bool = False


class _VehicleSpec(_Block):
    mass: _Positive = None
    gravity: _Positive = None
    inertia: _Positive = None
    arm: _Positive = None


class _ActuatorSpec(_Block):
    time_constant: _Positive = None     # None: no lag
    gain: _Positive = 1.0
    thrust_min: _NonNegative = 0.0
    thrust_max: _Positive = None        # None: no rotor limit


class _PlantSpec(_VehicleSpec):
    actuator: _ActuatorSpec | None = None


class _LagSpec(_Block):
    time_constant: _Positive
    gain: _Positive = 1.0


def _switch(what: str):
    """An option given as true/false or as a mapping of its settings (checked by its model)."""
    def check(value):
        if isinstance(value, (bool, dict)):
            return value
        raise _expected(f"true, false or a mapping of {what}")
    return BeforeValidator(check)


def _seed(value):
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**63:
        return value
    raise _expected("a whole number >= 0 (a seed)")


_Seed = Annotated[int, PlainValidator(_seed)]
_Fraction = _number("a number from 0 to 1", lambda v: 0 <= v <= 1)
_Rotor = _number("1 or 2", lambda v: v in (1, 2))


class _WindSpec(_Block):
    type: Literal["wind"]
    force: _Pair


class _GustSpec(_Block):
    type: Literal["gust"]
    force: _Pair
    start: _NonNegative
    duration: _Positive


class _RandomForceSpec(_Block):
    type: Literal["random_force"]
    std: _numbers(2, _NonNegative, "numbers >= 0")
    bandwidth: _Positive = 1.0
    seed: _Seed = 0


class _SensorNoiseSpec(_Block):
    type: Literal["sensor_noise"]
    std: _numbers(6, _NonNegative, "numbers >= 0")
    seed: _Seed = 0


class _RotorLossSpec(_Block):
    type: Literal["rotor_loss"]
    rotor: _Rotor
    fraction: _Fraction
    at: _NonNegative


_DISTURBANCES = {"wind": Wind, "gust": Gust, "random_force": RandomForce,
                 "sensor_noise": SensorNoise, "rotor_loss": RotorLoss}


def _disturbance_list(value):
    if isinstance(value, list):
        return value
    raise _expected("a list of disturbances (each a mapping with a type)")


def _distribution(value):
    if (isinstance(value, dict) and len(value) == 1
            and next(iter(value)) in ("uniform", "normal", "loguniform", "integers")):
        pair = next(iter(value.values()))
        if (isinstance(pair, list) and len(pair) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                        for v in pair)):
            return value
    raise _expected("{uniform: [low, high]}, {normal: [mean, std]}, {loguniform: [low, high]} "
                    "or {integers: [low, high]}")


def _grid_values(value):
    if (isinstance(value, list) and value and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        return value
    raise _expected("a list of numbers")


def _count(value):
    if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= 1_000_000:
        return value
    raise _expected("a whole number from 1 to 1000000")


class _SweepSpec(_Block):
    samples: Annotated[int, PlainValidator(_count)] = 100
    seed: Annotated[int, PlainValidator(_seed)] = 0
    vary: dict[str, Annotated[dict, PlainValidator(_distribution)]] = {}
    grid: dict[str, Annotated[list, PlainValidator(_grid_values)]] = {}


INTEGRAL_WEIGHTS = (1000.0, 1000.0)   # LQI weights on ∫e_X, ∫e_Z (beside the default Q = 10·I)


class _IntegralSpec(_Block):
    weights: _numbers(2, _Positive, "numbers > 0") = INTEGRAL_WEIGHTS


class _AdaptationSpec(_Block):
    rates: _numbers(3, _Positive, "numbers > 0") = Adaptation.rates


class _ControllerSpec(_Block):
    feedback: _one_of("none", "lqr") = "lqr"
    feedforward: _one_of("inversion", "hover") = "inversion"
    gain: _one_of("frozen", "finite_horizon", "hover") = "frozen"
    Qf: _one_of("zero", "Q", "are") = "zero"
    lag_compensation: Annotated[bool | _LagSpec, _switch("time_constant, gain")] = False
    integral: Annotated[bool | _IntegralSpec, _switch("weights")] = False
    adaptation: Annotated[bool | _AdaptationSpec, _switch("rates")] = False
    Q: _numbers(6, _NonNegative, "numbers >= 0") = (10.0,) * 6
    R: _numbers(2, _Positive, "numbers > 0") = (1.0, 1.0)
    gain_spacing: _Positive = 0.1
    sampling: _one_of("continuous", "step") = "continuous"


class _AbortSpec(_Block):
    position_error: _Positive = 10.0


class _ScenarioSpec(_Block):
    name: _Name = None                   # None: the file's stem
    description: _string("a string") = ""
    duration: _Positive = 20.0
    timestep: _Positive = 0.001
    integrator: _one_of("RK4", "Euler", "implicit", "implicitfast") = "RK4"
    trajectory: Annotated[_HoverSpec | _CircleSpec | _FigureEightSpec | _WaypointsSpec
                          | _RestToRestSpec | _CsvSpec, Field(discriminator="type")] = None   # None: Circle()
    model: _VehicleSpec = Field(default_factory=_VehicleSpec)
    plant: _PlantSpec = Field(default_factory=_PlantSpec)
    controller: _ControllerSpec = Field(default_factory=_ControllerSpec)
    initial_state: Annotated[tuple[_Number, ...] | None,
                             BeforeValidator(_initial_state)] = None   # None: on the reference
    abort: _AbortSpec = Field(default_factory=_AbortSpec)
    log: _string("a file path", bool) = None   # None: logs/<name>.mcap
    model_file: _string("an MJCF file path", bool) = None   # None: models/planar_quad.xml
    sweep: _SweepSpec = None
    disturbances: Annotated[list[Annotated[_WindSpec | _GustSpec | _RandomForceSpec | _SensorNoiseSpec
                                           | _RotorLossSpec, Field(discriminator="type")]],
                            BeforeValidator(_disturbance_list)] = []


# --- YAML with line numbers.

MAX_BYTES = 1 << 20     # a scenario is a page of text; refuse anything near this before reading
MAX_DEPTH = 32          # nesting; the real schema needs 4
MAX_ALIASES = 64        # anchors are for merging a few blocks, not for expanding documents


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads floats like 1e-3, which YAML 1.1 would read as text.

    It also bounds nesting and aliases while composing, so hostile documents
    (deep nesting, "billion laughs") are refused at once instead of exhausting
    the stack or memory.
    """

    _depth = 0
    _aliases = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_ALIASES:
                raise yaml.composer.ComposerError(None, None, f"more than {MAX_ALIASES} aliases",
                                                  self.peek_event().start_mark)
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.composer.ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels",
                                                  self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_object(self, node, deep=False):
        try:
            return super().construct_object(node, deep)
        except (ValueError, TypeError, AttributeError):   # e.g. `!!float abc`: give it a line
            raise yaml.constructor.ConstructorError(
                None, None, f"cannot read {node.value!r} as {node.tag}", node.start_mark) from None


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"), list("-+0123456789"))


def _problem(source: str, line: int, path: tuple, message: str) -> ScenarioError:
    field = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")
    where = f"{field}: " if field else ""
    return ScenarioError(" ".join(f"{source}:{line}: {where}{message}".split()))


def _line_map(root: yaml.Node, source: str) -> dict[tuple, int]:
    """Key path -> 1-based line of the key (of the item, in lists). Refuses duplicate keys."""
    lines = {(): root.start_mark.line + 1}
    seen = set()

    def walk(node, path):
        if id(node) in seen:      # an alias: lines stay those of its first occurrence
            return
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                line, key_path = key.start_mark.line + 1, path + (key.value,)
                if key.tag == "tag:yaml.org,2002:merge":
                    continue      # fields merged in by `<<: *x` report the mapping's line
                if key.tag != "tag:yaml.org,2002:str":
                    shown = key.value if isinstance(key, yaml.ScalarNode) else "a collection"
                    raise _problem(source, line, path, f"expected field names, got {shown}")
                if key_path in lines:
                    raise _problem(source, line, key_path,
                                   f"duplicate field (first on line {lines[key_path]})")
                lines[key_path] = line
                walk(value, key_path)
        elif isinstance(node, yaml.SequenceNode):
            for index, item in enumerate(node.value):
                lines[path + (index,)] = item.start_mark.line + 1
                walk(item, path + (index,))

    walk(root, ())
    return lines


def read_yaml(text: str) -> Any:
    """A scenario's YAML as plain data, read as parse_scenario reads it (1e-3 is a float)."""
    return _load_yaml(text, "scenario")[0]


def _load_yaml(text: str, source: str) -> tuple[Any, dict[tuple, int]]:
    loader = None
    try:
        loader = _Loader(text)   # the reader refuses forbidden characters right here
        node = loader.get_single_node()
        if node is None:
            raise ScenarioError(f"{source}:1: expected a mapping of scenario fields, "
                                f"got an empty file")
        lines = _line_map(node, source)       # before construction, which flattens merges
        return loader.construct_document(node), lines
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        detail = exc.problem or exc.context
        if exc.problem and exc.context:   # e.g. "(while parsing a flow sequence on line 3)"
            started = f" on line {exc.context_mark.line + 1}" if exc.context_mark else ""
            detail += f" ({exc.context}{started})"
        raise _problem(source, mark.line + 1 if mark else 1, (),
                       f"not valid YAML: {detail}") from None
    except yaml.reader.ReaderError as exc:   # a character YAML forbids, e.g. NUL
        raise _problem(source, text.count("\n", 0, exc.position) + 1, (),
                       f"not valid YAML: unacceptable character #x{exc.character:04x}: "
                       f"{exc.reason}") from None
    except RecursionError:
        raise ScenarioError(f"{source}: not valid YAML: nested too deeply") from None
    finally:
        if loader is not None:
            loader.dispose()


# --- Pydantic errors -> (path, message).

def _show(value: Any) -> str:
    """A value as YAML would write it (strings quoted), on one line, bounded in length."""
    shown = repr(value) if isinstance(value, str) else yaml.safe_dump(
        value, default_flow_style=True, sort_keys=False, width=math.inf).removesuffix("\n...\n")
    shown = " ".join(shown.split())
    return shown if len(shown) <= 60 else shown[:57] + "..."


def _describe(error: dict) -> tuple[tuple, str]:
    loc, kind, ctx = error["loc"], error["type"], error.get("ctx") or {}
    if loc[:1] == ("trajectory",) and len(loc) > 1 and loc[1] in TRAJECTORY_TYPES:
        loc = loc[:1] + loc[2:]   # pydantic adds the union's tag to the path; the file has none
    types = "one of: " + ", ".join(TRAJECTORY_TYPES)
    if kind == "expected":
        return loc, f"expected {ctx['expected']}, got {_show(error['input'])}"
    if kind == "unknown_field":
        return loc + (ctx["field"],), f"unknown field (expected one of: {ctx['known']})"
    if kind == "union_tag_invalid":
        return loc + ("type",), f"expected {types}, got {_show(error['input']['type'])}"
    if kind == "union_tag_not_found":
        return loc + ("type",), f"expected {types}, got nothing"
    if kind == "model_attributes_type":   # only the trajectory union gets here
        return loc, f"expected a mapping with a type ({types}), got {_show(error['input'])}"
    if kind == "missing":
        return loc, "required field is missing"
    return loc, f"{error['msg']}, got {_show(error['input'])}"


def _first_problem(exc: pydantic.ValidationError, source: str,
                   lines: dict[tuple, int]) -> ScenarioError:
    def line_of(loc):
        while loc not in lines:   # a missing field: the line of the enclosing mapping
            loc = loc[:-1]
        return lines[loc]

    problems = sorted((_describe(error) for error in exc.errors(include_url=False)),
                      key=lambda problem: line_of(problem[0]))   # first in the file first
    loc, message = problems[0]
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return _problem(source, line_of(loc), loc, message + more)


def _check_steps(spec: _ScenarioSpec, source: str, lines: dict[tuple, int]) -> None:
    """dm_control's rule: duration is a whole multiple of timestep, never rounded."""
    duration, timestep = spec.duration, spec.timestep
    given = spec.model_fields_set
    blame = ("timestep",) if "timestep" in given and "duration" not in given else ("duration",)
    where = lines.get(blame, lines[()])
    ratio = duration / timestep
    if timestep > duration:
        problem = (f"expected timestep <= duration, "
                   f"got timestep {timestep!r} > duration {duration!r}")
    elif ratio > MAX_STEPS:   # compared as floats: nothing the size of n_steps is built
        problem = (f"expected at most {MAX_STEPS} steps, got {ratio:.0f} "
                   f"(duration {duration!r} / timestep {timestep!r})")
    elif abs(ratio - round(ratio)) > 1e-9 * ratio:
        problem = (f"expected duration a whole multiple of timestep, "
                   f"got {duration!r} / {timestep!r} = {ratio:.10g} steps")
    else:
        return
    raise _problem(source, where, blame, problem)


def _trajectory(shape, duration: float, source: str, lines: dict, path: pathlib.Path | None):
    """The trajectory object of a validated `trajectory:` block (None: the default circle)."""
    if shape is None:
        return Circle()
    fields = shape.model_dump(exclude_unset=True, exclude={"type", "hold_end"})
    line = lines.get(("trajectory",), 1)
    try:
        if shape.type == "waypoints":
            timed = "times" in fields
            limited = "max_speed" in fields or "max_acceleration" in fields
            if timed == limited or (limited and len(fields) != 3):
                raise ValueError("give either times, or both max_speed and max_acceleration")
            trajectory = (MinimumSnap(fields["points"], fields["times"]) if timed else
                          MinimumSnap.from_limits(fields["points"], max_speed=fields["max_speed"],
                                                  max_acceleration=fields["max_acceleration"]))
        elif shape.type == "rest_to_rest":
            trajectory = RestToRest(**fields)
        elif shape.type == "csv":
            folder = path.parent if path is not None else pathlib.Path(".")
            trajectory = from_csv(folder / fields["file"])
        else:
            return _TRAJECTORIES[shape.type](**fields)
    except ValueError as error:
        raise _problem(source, line, ("trajectory",), str(error)) from None
    if trajectory.t_end < duration - 1e-12 and not shape.hold_end:
        raise _problem(source, line, ("trajectory",),
                       f"expected a trajectory lasting the run's {duration:g} s, got one ending "
                       f"at t = {trajectory.t_end:g} s (set hold_end: true to hold its last point)")
    return trajectory


def _lag(option, plant_lag, source, lines) -> Actuator | None:
    """`lag_compensation: true` inverts the plant's lag as the controller's belief; a mapping gives its own."""
    if option is False:
        return None
    if option is True:
        if plant_lag is None or plant_lag.time_constant is None:
            raise _problem(source, lines.get(("controller", "lag_compensation"), 1),
                           ("controller", "lag_compensation"),
                           "expected a plant.actuator.time_constant to compensate, or a mapping "
                           "{time_constant, gain}, got true with no lag")
        return Actuator(time_constant=plant_lag.time_constant, gain=plant_lag.gain)
    return Actuator(time_constant=option.time_constant, gain=option.gain)


def _sweep(block, source: str, lines: dict):
    """The sweep block as a SweepSpec; its consistency errors carry the block's line."""
    if block is None:
        return None
    try:
        return SweepSpec(samples=block.samples, seed=block.seed,
                         vary=tuple((f, *next(iter(d.items()))[:1], *next(iter(d.values())))
                                    for f, d in block.vary.items()),
                         grid=tuple((f, tuple(float(v) for v in values)) for f, values in block.grid.items()))
    except ScenarioError as error:
        raise ScenarioError(f"{source}:{lines.get(('sweep',), 1)}: {error}") from None


def parse_scenario(text: str, *, source: str, defaults: Vehicle,
                   path: pathlib.Path | None = None) -> Scenario:
    """Validate scenario YAML. `defaults` is the MJCF vehicle; `path` gives the default name."""
    data, lines = _load_yaml(text, source)
    try:
        spec = _ScenarioSpec.model_validate(data)
    except pydantic.ValidationError as exc:
        raise _first_problem(exc, source, lines) from None
    _check_steps(spec, source, lines)

    name = spec.name if spec.name is not None else (path.stem if path else "scenario")
    model = dataclasses.replace(defaults, **spec.model.model_dump(exclude_unset=True))
    plant = dataclasses.replace(
        model, **spec.plant.model_dump(exclude_unset=True, exclude={"actuator"}))
    lag, shape, controller = spec.plant.actuator, spec.trajectory, spec.controller
    trajectory = _trajectory(shape, spec.duration, source, lines, path)
    return Scenario(
        name=name, description=spec.description, duration=spec.duration,
        timestep=spec.timestep, integrator=spec.integrator, trajectory=trajectory,
        model=model, plant=plant,
        actuator=None if lag is None else Actuator(**lag.model_dump()),
        feedback=controller.feedback,
        controller=ControllerOptions(
            feedforward=controller.feedforward, gain=controller.gain, Qf=controller.Qf,
            lag_compensation=_lag(controller.lag_compensation, lag, source, lines),
            integral=(None if controller.integral is False else INTEGRAL_WEIGHTS
                      if controller.integral is True else tuple(controller.integral.weights)),
            adaptation=(None if controller.adaptation is False else Adaptation()
                        if controller.adaptation is True else Adaptation(tuple(controller.adaptation.rates))),
            sampling=controller.sampling),
        weights=LqrWeights(Q=tuple(controller.Q), R=tuple(controller.R)),
        gain_spacing=controller.gain_spacing, initial_state=spec.initial_state,
        abort_position_error=spec.abort.position_error,
        log=pathlib.Path(spec.log if spec.log is not None else f"logs/{name}.mcap"),
        source=source, text=text, path=path, sweep=_sweep(spec.sweep, source, lines),
        disturbances=Disturbances(tuple(
            _DISTURBANCES[d.type](**{k: (int(v) if k == "rotor" else v)
                                     for k, v in d.model_dump(exclude={"type"}).items()})
            for d in spec.disturbances)),
        model_file=None if spec.model_file is None else
        (path.parent if path is not None else pathlib.Path(".")) / spec.model_file)


def load_scenario(path: str | os.PathLike, *, defaults: Vehicle) -> Scenario:
    """Read and validate a scenario file; every failure is a one-line ScenarioError."""
    source, file = os.fspath(path), pathlib.Path(path)
    try:
        if file.is_file() and file.stat().st_size > MAX_BYTES:
            raise ScenarioError(f"{source}: {file.stat().st_size} bytes, expected a scenario file of "
                                f"at most {MAX_BYTES} bytes")
        raw = file.read_bytes()   # bytes, so that `text` keeps the file's line endings
    except FileNotFoundError:
        raise ScenarioError(f"{source}: no such scenario file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{source}: is a directory, expected a scenario file") from None
    except PermissionError:
        raise ScenarioError(f"{source}: cannot read the scenario file (permission denied)") from None
    except OSError as exc:
        raise ScenarioError(f"{source}: cannot read the scenario file ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(f"{source}:{line}: not UTF-8 text "
                            f"(byte 0x{raw[exc.start]:02x} at offset {exc.start})") from None
    return parse_scenario(text, source=source, defaults=defaults, path=file)


def load_resolved(path: str | os.PathLike) -> Scenario:
    """The scenario with its model's defaults: the shipped MJCF's, or its own `model_file`'s."""
    from planquad.sim.plant import default_vehicle   # compiles the MJCF: mujoco

    scenario = load_scenario(path, defaults=default_vehicle())
    if scenario.model_file is not None:
        scenario = load_scenario(path, defaults=default_vehicle(scenario.model_file))
    return scenario
