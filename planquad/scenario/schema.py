"""The scenario's schema, in a small declarative validator of YAML data.

A spec checks one value of plain YAML data (dicts, lists, str, int, float, bool,
None) and returns it validated: numbers as floats, lists of numbers as tuples,
a mapping as `Fields` (every field, defaults filled in, and the keys the file
gave). Every problem is collected, not just the first, as `(path, message)`
with path a tuple of keys and list indices, in the spec's order; the loader
turns them into `FILE:LINE: field.path: expected ..., got ...`.

In house rather than pydantic, because `planquad run` imports this at startup:
pydantic and the models it builds cost ~200 ms there, this costs about nothing.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
from typing import Any, Callable

import yaml

from planquad.avionics.estimator import EstimatorOptions
from planquad.controllers.tracking import Adaptation
from planquad.factories import is_factory_path
from planquad.scenario.cost import MIN_TIMESTEP

FieldPath = tuple   # of keys and list indices: ("controller", "Q", 1) is controller.Q[1]
Problems = list[tuple[FieldPath, str]]
REQUIRED = object()       # the default of a field the file must give
ALL_DEFAULTS = object()   # the default of a block field: that block with each field at its default


def show(value: Any) -> str:
    """A value as YAML would write it (strings quoted), on one line, bounded in length."""
    shown = repr(value) if isinstance(value, str) else yaml.safe_dump(
        value, default_flow_style=True, sort_keys=False, width=math.inf).removesuffix("\n...\n")
    shown = " ".join(shown.split())
    return shown if len(shown) <= 60 else shown[:57] + "..."


def _refuse(problems: Problems, path: FieldPath, expected: str, value: Any) -> None:
    problems.append((path, f"expected {expected}, got {show(value)}"))


class Spec:
    """What a value must be. `check` returns it validated, or appends what is wrong to
    `problems` (and returns None: with problems, the caller reports them, not the value)."""

    def fits(self, value: Any) -> bool:
        """Whether the value has this spec's shape (what `Either` chooses by)."""
        raise NotImplementedError

    def check(self, value: Any, path: FieldPath, problems: Problems) -> Any:
        raise NotImplementedError


def validate(spec: Spec, data: Any) -> tuple[Any, Problems]:
    """`data` checked by `spec`: (the validated value, every problem in the spec's order)."""
    problems: Problems = []
    value = spec.check(data, (), problems)
    return value, problems


def _same(value: Any) -> Any:
    return value


@dataclasses.dataclass(frozen=True)
class Leaf(Spec):
    """A single value: accepted when `ok(value)`, kept as `convert(value)`."""

    expected: str
    ok: Callable[[Any], bool]
    convert: Callable[[Any], Any] = _same

    def fits(self, value):
        return bool(self.ok(value))

    def check(self, value, path, problems):
        if self.fits(value):
            return self.convert(value)
        _refuse(problems, path, self.expected, value)
        return None


@dataclasses.dataclass(frozen=True)
class ListOf(Spec):
    """A list whose length `fits_length`, each item checked by `item`: a tuple."""

    expected: str
    item: Spec
    fits_length: Callable[[int], bool] = lambda n: True

    def fits(self, value):
        return isinstance(value, list) and self.fits_length(len(value))

    def check(self, value, path, problems):
        if not self.fits(value):   # the list as a whole is wrong: one problem, not one per item
            _refuse(problems, path, self.expected, value)
            return None
        return tuple(self.item.check(item, path + (index,), problems) for index, item in enumerate(value))


@dataclasses.dataclass(frozen=True)
class MapOf(Spec):
    """A mapping of names the file chooses (sweep fields) to values checked by `value`: a dict.
    `key`: what a name must be (None: any), said by `key_expected`."""

    value: Spec
    key: Callable[[Any], bool] | None = None
    key_expected: str = ""

    def fits(self, value):
        return isinstance(value, dict)

    def check(self, value, path, problems):
        if not self.fits(value):
            problems.append((path, f"expected a mapping of fields, got {show(value)}"))
            return None
        wrong = [key for key in value if not self.key(key)] if self.key is not None else []
        if wrong:
            problems.append((path, f"expected {self.key_expected}, got the name {show(wrong[0])}"))
            return None
        return {key: self.value.check(item, path + (key,), problems) for key, item in value.items()}


@dataclasses.dataclass(frozen=True)
class Either(Spec):
    """One of a few shapes (true/false or a mapping, say): the first alternative whose
    shape the value has checks it; a value of no alternative's shape is refused as a whole."""

    expected: str
    alternatives: tuple[Spec, ...]

    def fits(self, value):
        return any(alternative.fits(value) for alternative in self.alternatives)

    def check(self, value, path, problems):
        for alternative in self.alternatives:
            if alternative.fits(value):
                return alternative.check(value, path, problems)
        _refuse(problems, path, self.expected, value)
        return None


@dataclasses.dataclass(frozen=True)
class Nullable(Spec):
    """`null` (None), or what `spec` accepts (whose own message refuses the rest)."""

    spec: Spec

    def fits(self, value):
        return value is None or self.spec.fits(value)

    def check(self, value, path, problems):
        return None if value is None else self.spec.check(value, path, problems)


@dataclasses.dataclass(frozen=True)
class Field:
    """A block's field: its spec, and the value it takes when the file leaves it out."""

    spec: Spec
    default: Any = REQUIRED   # defaults are shared between scenarios: keep them immutable


class Fields(dict):
    """A validated block: every field by name, defaults filled in."""

    def __init__(self, values: dict, keys_given: frozenset):
        super().__init__(values)
        self.keys_given = keys_given   # the fields the file gave, whatever their value

    def given(self, *, without: frozenset = frozenset()) -> dict:
        """The fields the file gave (not those filled by default), less `without`."""
        return {key: value for key, value in self.items() if key in self.keys_given and key not in without}


class Block(Spec):
    """A mapping of known fields. An unknown field refuses the whole block, naming the known ones."""

    def __init__(self, **fields: Field):
        self.fields = fields
        self.known = ", ".join(fields)

    def fits(self, value):
        return isinstance(value, dict)

    def check(self, value, path, problems):
        if not self.fits(value):
            _refuse(problems, path, f"a mapping of: {self.known}", value)
            hint = self._field_taking(value)
            if hint:   # `controller: mpc` meant `controller: {feedback: mpc}`: say so
                block = f"{path[-1]}: " if path else ""
                problems[-1] = (path, f"{problems[-1][1]} (a block, not a value: to set its field {hint}, "
                                      f"write {block}{{{hint}: {value}}})")
            return None
        unknown = [key for key in value if key not in self.fields]
        if unknown:   # the first one only, and the rest of the block unchecked: likely a typo
            problems.append((path + (unknown[0],), f"unknown field (expected one of: {self.known})"))
            return None
        values = {}
        for name, field in self.fields.items():   # in the spec's order, so problems are too
            if name in value:
                values[name] = field.spec.check(value[name], path + (name,), problems)
            elif field.default is REQUIRED:
                problems.append((path + (name,), "required field is missing"))
            elif field.default is ALL_DEFAULTS:   # built afresh: a Fields is a (mutable) dict
                values[name] = field.spec.check({}, path + (name,), problems)
            else:
                values[name] = field.default
        return Fields(values, frozenset(value))


    def _field_taking(self, value) -> str | None:
        """The first field whose choices name the word `value`, if any (None for anything else)."""
        if not isinstance(value, str):
            return None
        return next((name for name, field in self.fields.items()
                     if isinstance(field.spec, Leaf) and field.spec.expected.startswith("one of: ")
                     and field.spec.fits(value)), None)


class TaggedUnion(Spec):
    """A mapping whose `type` names the block that checks it (`type` is that block's first field)."""

    def __init__(self, **variants: Block):
        self.variants = variants
        self.tags = "one of: " + ", ".join(variants)

    def fits(self, value):
        return isinstance(value, dict)

    def check(self, value, path, problems):
        if not self.fits(value):
            _refuse(problems, path, f"a mapping with a type ({self.tags})", value)
        elif "type" not in value:
            problems.append((path + ("type",), f"expected {self.tags}, got nothing"))
        elif not (isinstance(value["type"], str) and value["type"] in self.variants):   # [1] is unhashable
            _refuse(problems, path + ("type",), self.tags, value["type"])
        else:   # the block has no tag in its path: the file has none
            return self.variants[value["type"]].check(value, path, problems)
        return None


# --- Field checkers.

def _is_number(value: Any) -> bool:
    # bool is an int subclass (and YAML 1.1 reads `yes` as one): not a number here.
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _as_float(value: int | float) -> float:
    try:
        return float(value)
    except OverflowError:   # an int too large for a float
        return math.inf


def _is_finite_number(value: Any) -> bool:
    return _is_number(value) and math.isfinite(_as_float(value))


def number(expected: str, ok: Callable[[float], bool] = lambda v: True) -> Leaf:
    """A finite number (int or float, never bool) with `ok(it)`, kept as a float."""
    return Leaf(expected, lambda value: _is_finite_number(value) and ok(_as_float(value)), _as_float)


def numbers(count: int, item: Spec, what: str) -> ListOf:
    """A list of exactly `count` items, e.g. "a list of 2 numbers > 0"."""
    return ListOf(f"a list of {count} {what}", item, lambda n: n == count)


def string(expected: str, ok: Callable[[str], Any] = lambda s: True) -> Leaf:
    return Leaf(expected, lambda value: isinstance(value, str) and bool(ok(value)))


def one_of(*choices: str) -> Leaf:
    return string("one of: " + ", ".join(choices), lambda s: s in choices)


def whole(expected: str, low: int, high: int) -> Leaf:
    """An int (never bool) from low to high inclusive, kept as an int."""
    return Leaf(expected, lambda value: _is_number(value) and isinstance(value, int) and low <= value <= high)


def switch(what: str, settings: Block) -> Either:
    """An option given as true/false or as a mapping of its settings."""
    return Either(f"true, false or a mapping of {what}", (BOOL, settings))


NUMBER = number("a number")
POSITIVE = number("a number > 0", lambda v: v > 0)
NON_NEGATIVE = number("a number >= 0", lambda v: v >= 0)
PAIR = numbers(2, NUMBER, "numbers")
BOOL = Leaf("true or false", lambda value: isinstance(value, bool))
SEED = whole("a whole number >= 0 (a seed)", 0, 2**63 - 1)
FILE_PATH = string("a file path", bool)   # any non-empty string
TAG = Leaf("a type", lambda value: True)   # TaggedUnion has checked it already
FACTORY = string("a factory 'package.module:name'", is_factory_path)
# A Python object's record (planquad.scenario.objects): its class, its source's SHA-256, a description.
CLASS = string("a class 'package.module:QualName'", lambda s: len(s) <= 200 and re.fullmatch(
    r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_<][A-Za-z0-9_.<>]*", s) is not None)   # <locals> too
SHA256_OR_NULL = Leaf("a SHA-256 (64 hex digits) or null", lambda value: value is None or (
    isinstance(value, str) and re.fullmatch(r"[0-9a-f]{64}", value) is not None))
DESCRIPTION = string("a one-line description (at most 200 characters)", lambda s: len(s) <= 200 and s.isprintable())


def _is_text(value: Any) -> bool:
    """A string JSON can carry: UTF-8 (YAML's "\\ud800" escape makes a lone surrogate, which is not)."""
    if not isinstance(value, str):
        return False
    try:
        value.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _is_param(value: Any) -> bool:
    """A factory parameter: a number (an integer within 64 bits: the log's JSON holds it), a
    string, true/false, or a list of those, at most MAX_PARAM_ITEMS."""
    def scalar(v):
        if isinstance(v, int) and not isinstance(v, bool):
            return -2**63 <= v < 2**63
        return _is_finite_number(v) or isinstance(v, bool) or _is_text(v)
    return scalar(value) or (isinstance(value, list) and len(value) <= MAX_PARAM_ITEMS and all(map(scalar, value)))


MAX_PARAM_ITEMS = 10_000
PARAMS = MapOf(Leaf("a number (integers within 64 bits), a UTF-8 string, true/false or a list of them",
                    _is_param), key=lambda k: isinstance(k, str) and k.isidentifier() and len(k) <= 64,
               key_expected="parameter names (Python identifiers, the factory's keyword arguments)")
# The name becomes a file name (logs/<name>.mcap) and is printed: one plain word of printable
# characters (no escape sequence reaches a terminal), short enough for any file system.
MAX_NAME = 128
NAME = string(f"a name (printable, no spaces or slashes, at most {MAX_NAME} characters)",
              lambda s: len(s) <= MAX_NAME and s.isprintable() and re.fullmatch(r"[^/\\\s]+", s))

# --- The scenario's blocks. Fields that default to None are filled after validation from a
# fallback (the MJCF vehicle, the model, a trajectory dataclass's own defaults), so no number
# is repeated here.

TRAJECTORY = TaggedUnion(
    hover=Block(type=Field(TAG), position=Field(PAIR, None)),
    circle=Block(type=Field(TAG), radius=Field(POSITIVE, None), period=Field(POSITIVE, None),
                 center=Field(PAIR, None), phase=Field(NUMBER, None)),
    figure_eight=Block(type=Field(TAG), width=Field(POSITIVE, None), height=Field(POSITIVE, None),
                       period=Field(POSITIVE, None), center=Field(PAIR, None)),
    waypoints=Block(type=Field(TAG),
                    points=Field(ListOf("a list of at least 2 [X, Z] points", PAIR, lambda n: n >= 2)),
                    times=Field(ListOf("a list of at least 2 times", NUMBER, lambda n: n >= 2), None),
                    max_speed=Field(POSITIVE, None), max_acceleration=Field(POSITIVE, None),
                    t0=Field(NUMBER, None), hold_end=Field(BOOL, False)),
    rest_to_rest=Block(type=Field(TAG), start=Field(PAIR), end=Field(PAIR), duration=Field(POSITIVE),
                       t0=Field(NUMBER, None), hold_end=Field(BOOL, False)),
    csv=Block(type=Field(TAG), file=Field(FILE_PATH), hold_end=Field(BOOL, False)),
    python=Block(type=Field(TAG), factory=Field(FACTORY), params=Field(PARAMS, types.MappingProxyType({}))),
    # A Python object given in Python (scenario.replace(trajectory=obj)): recorded, not rebuilt.
    object=Block(type=Field(TAG), **{"class": Field(CLASS)}, class_sha256=Field(SHA256_OR_NULL, None),
                 description=Field(DESCRIPTION, ""), params=Field(PARAMS, types.MappingProxyType({})),
                 hold_end=Field(BOOL, False)),
)
# A reference flown on a time map s(t) (planquad.reference.retime, `planquad check --retime`): the
# reference is data (not a user's code or object), ds/dt a uniform rate or B-spline coefficients.
MAX_RATES = 2_000
_RETIMABLE = TaggedUnion(**{name: block for name, block in TRAJECTORY.variants.items()
                            if name not in ("python", "object")})
TRAJECTORY.variants["retimed"] = Block(
    type=Field(TAG), reference=Field(_RETIMABLE), duration=Field(POSITIVE),
    rates=Field(ListOf(f"a list of 1 or 6 to {MAX_RATES} numbers > 0 (ds/dt: 1, uniform, or the B-spline "
                       f"coefficients)", POSITIVE, lambda n: n == 1 or 6 <= n <= MAX_RATES)))
TRAJECTORY.tags = "one of: " + ", ".join(TRAJECTORY.variants)
TRAJECTORY_TYPES = tuple(TRAJECTORY.variants)

VEHICLE = Block(mass=Field(POSITIVE, None), gravity=Field(POSITIVE, None),
                inertia=Field(POSITIVE, None), arm=Field(POSITIVE, None))
class Keyed(Spec):
    """A mapping whose `key` field (absent: the first variant) names the block that checks it."""

    def __init__(self, key: str, **variants: Block):
        self.key, self.variants = key, variants
        self.tags = "one of: " + ", ".join(variants)

    def fits(self, value):
        return isinstance(value, dict)

    def check(self, value, path, problems):
        if not self.fits(value):
            return next(iter(self.variants.values())).check(value, path, problems)
        tag = value.get(self.key, next(iter(self.variants)))
        if not (isinstance(tag, str) and tag in self.variants):
            _refuse(problems, path + (self.key,), self.tags, tag)
            return None
        return self.variants[tag].check(value, path, problems)


LAG = Block(model=Field(one_of("lag", "motor"), "lag"),
            time_constant=Field(POSITIVE, None),   # None: no lag
            gain=Field(POSITIVE, 1.0),
            thrust_min=Field(NON_NEGATIVE, 0.0),
            thrust_max=Field(POSITIVE, None))       # None: no rotor limit
BATTERY = Block(voltage=Field(POSITIVE), voltage_empty=Field(NON_NEGATIVE), capacity=Field(POSITIVE),
                efficiency=Field(number("a number > 0 and <= 1", lambda v: 0 < v <= 1), 1.0))
MOTOR = Block(model=Field(TAG),                              # motors with a speed (planquad.vehicle.motor)
              time_constant=Field(POSITIVE),                 # tau_m, s
              thrust_coefficient=Field(POSITIVE),            # k_T, N/(rad/s)^2
              torque_coefficient=Field(NON_NEGATIVE, 0.0),   # k_Q, N m/(rad/s)^2
              speed_min=Field(NON_NEGATIVE, 0.0),            # rad/s
              speed_max=Field(POSITIVE, None),               # rad/s; None: no limit
              acceleration_max=Field(POSITIVE, None),        # rad/s^2; None: no limit
              battery=Field(Nullable(BATTERY), None))
ACTUATOR = Keyed("model", lag=LAG, motor=MOTOR)
PLANT = Block(**VEHICLE.fields, actuator=Field(Nullable(ACTUATOR), None))

_FRACTION = number("a number from 0 to 1", lambda v: 0 <= v <= 1)
_ROTOR = number("1 or 2", lambda v: v in (1, 2))
DISTURBANCE = TaggedUnion(
    wind=Block(type=Field(TAG), force=Field(PAIR)),
    gust=Block(type=Field(TAG), force=Field(PAIR), start=Field(NON_NEGATIVE), duration=Field(POSITIVE)),
    random_force=Block(type=Field(TAG), std=Field(numbers(2, NON_NEGATIVE, "numbers >= 0")),
                       bandwidth=Field(POSITIVE, 1.0), seed=Field(SEED, 0)),
    sensor_noise=Block(type=Field(TAG), std=Field(numbers(6, NON_NEGATIVE, "numbers >= 0")),
                       seed=Field(SEED, 0)),
    rotor_loss=Block(type=Field(TAG), rotor=Field(_ROTOR), fraction=Field(_FRACTION), at=Field(NON_NEGATIVE)),
    dryden=Block(type=Field(TAG), severity=Field(one_of("light", "moderate", "severe"), "light"),
                 intensity=Field(Nullable(numbers(2, NON_NEGATIVE, "numbers >= 0")), None),
                 altitude=Field(POSITIVE, 10.0), scale_lengths=Field(Nullable(numbers(2, POSITIVE, "numbers > 0")), None),
                 airspeed=Field(POSITIVE, 5.0), drag=Field(numbers(2, NON_NEGATIVE, "numbers >= 0"), (0.1, 0.1)),
                 seed=Field(SEED, 0), sample_time=Field(number("a number >= 0.0001", lambda v: v >= 1e-4), 0.002)),
    white_force=Block(type=Field(TAG), std=Field(numbers(2, NON_NEGATIVE, "numbers >= 0")),
                      hold=Field(POSITIVE, None), seed=Field(SEED, 0)),   # hold None: the timestep
)


def _is_distribution(value: Any) -> bool:
    if not (isinstance(value, dict) and len(value) == 1
            and next(iter(value)) in ("uniform", "normal", "loguniform", "integers")):
        return False
    pair = next(iter(value.values()))
    return isinstance(pair, list) and len(pair) == 2 and all(map(_is_finite_number, pair))


SWEEP = Block(
    samples=Field(whole("a whole number from 1 to 1000000", 1, 1_000_000), 100),
    seed=Field(SEED, 0),
    vary=Field(MapOf(Leaf("{uniform: [low, high]}, {normal: [mean, std]}, {loguniform: [low, high]} "
                          "or {integers: [low, high]}", _is_distribution)), types.MappingProxyType({})),
    grid=Field(MapOf(Leaf("a list of numbers", lambda value: isinstance(value, list) and bool(value)
                          and all(map(_is_finite_number, value)))), types.MappingProxyType({})),
)

INTEGRAL_WEIGHTS = (1000.0, 1000.0)   # LQI weights on ∫e_X, ∫e_Z (beside the default Q = 10·I)

CONTROLLER = Block(
    feedback=Field(one_of("none", "lqr", "mpc"), "lqr"),
    feedforward=Field(one_of("inversion", "hover", "drag_aware"), "inversion"),
    gain=Field(one_of("frozen", "finite_horizon", "hover", "discrete"), "frozen"),
    Qf=Field(one_of("zero", "Q", "are"), "zero"),
    lag_compensation=Field(switch("time_constant, gain", Block(
        time_constant=Field(POSITIVE), gain=Field(POSITIVE, 1.0))), False),
    integral=Field(switch("weights", Block(
        weights=Field(numbers(2, POSITIVE, "numbers > 0"), INTEGRAL_WEIGHTS))), False),
    adaptation=Field(switch("rates, gravity_bound", Block(
        rates=Field(numbers(3, POSITIVE, "numbers > 0"), Adaptation.rates),
        gravity_bound=Field(POSITIVE, Adaptation.dg_fraction))), False),
    Q=Field(numbers(6, NON_NEGATIVE, "numbers >= 0"), None),    # None: Bryson's (planquad.controllers.bryson)
    R=Field(numbers(2, POSITIVE, "numbers > 0"), None),
    gain_spacing=Field(POSITIVE, 0.1),
    sampling=Field(one_of("continuous", "step"), "continuous"),
    rate=Field(Nullable(POSITIVE), None),   # Hz; None (or null, as --set takes it out): every physics step
    delay=Field(NON_NEGATIVE, 0.0),   # s
    horizon=Field(whole("a whole number of control periods from 1 to 200", 1, 200), 20),   # mpc only
    thrust_rate_limit=Field(POSITIVE, None),   # N/s per rotor, mpc only; None: none
    attitude_limit=Field(POSITIVE, None),      # rad, |θ|, mpc only; None: none
    solver=Field(one_of("daqp", "osqp"), "daqp"),   # mpc only: its QP solver (docs/controllers.md, "MPC")
    type=Field(one_of("tracking", "python", "object"), "tracking"),   # python: a user's law, by its
    factory=Field(FACTORY, None),                                     # factory; object: one given in Python
    params=Field(PARAMS, types.MappingProxyType({})),
    **{"class": Field(CLASS, None)}, class_sha256=Field(SHA256_OR_NULL, None),   # type object's record
    description=Field(DESCRIPTION, ""),
)

_ONE_STD = Leaf("a number >= 0", lambda v: _is_finite_number(v) and v >= 0, lambda v: (_as_float(v),))
_ONE = Leaf("a number", _is_finite_number, lambda v: (_as_float(v),))


def _channel(std: Spec, value: Spec, zero: tuple) -> Block:
    """A sensor channel: its rate (Hz; None: every physics step), noise σ, bias, bias walk, seed."""
    return Block(rate=Field(POSITIVE, None), std=Field(std), bias=Field(value, zero),
                 bias_walk=Field(std, zero), seed=Field(SEED, 0))


SENSORS = Block(
    position=Field(Nullable(_channel(numbers(2, NON_NEGATIVE, "numbers >= 0"), PAIR, (0.0, 0.0))), None),
    attitude=Field(Nullable(_channel(_ONE_STD, _ONE, (0.0,))), None),
    rate=Field(Nullable(_channel(_ONE_STD, _ONE, (0.0,))), None),
)
ESTIMATOR = Block(
    type=Field(one_of("kalman")),
    process_noise_density=Field(numbers(3, NON_NEGATIVE, "numbers >= 0"), EstimatorOptions.process_noise_density),
    initial_std=Field(numbers(6, POSITIVE, "numbers > 0"), EstimatorOptions.initial_std),
    gyro_bias=Field(BOOL, EstimatorOptions.gyro_bias),
    gyro_bias_std=Field(POSITIVE, EstimatorOptions.gyro_bias_std),
    rotor_time_constant=Field(Nullable(POSITIVE), None),
    model_error=Field(BOOL, EstimatorOptions.model_error),
    model_error_density=Field(numbers(4, NON_NEGATIVE, "numbers >= 0"), EstimatorOptions.model_error_density),
    model_error_std=Field(numbers(4, POSITIVE, "numbers > 0"), EstimatorOptions.model_error_std),
    # planquad 0.5.0 and earlier (σ held per step): read from their logs only; a new file gets
    # the one-line fix to process_noise_density (planquad.scenario.loader._estimator)
    process_noise=Field(Nullable(numbers(3, NON_NEGATIVE, "numbers >= 0")), None),
)

# The vehicle's aerodynamics (planquad.sim.aero, docs/aerodynamics.md): a preset's values, each
# overridable; None: the preset's (zero without one; thrust_coefficient and rotor_radius then
# required by the terms that need them).
_COEFFICIENT = Nullable(NON_NEGATIVE)
AERODYNAMICS = Block(
    preset=Field(Nullable(one_of("crazyflie", "half_kg")), None),
    thrust_coefficient=Field(Nullable(POSITIVE), None),                     # N/(rad/s)^2
    parasitic_drag=Field(Nullable(numbers(2, NON_NEGATIVE, "numbers >= 0")), None),   # N/(m/s)^2
    rotor_drag=Field(_COEFFICIENT, None),            # N/((m/s)(rad/s))
    induced_drag=Field(_COEFFICIENT, None),          # N/((m/s)(rad/s))
    translational_lift=Field(_COEFFICIENT, None),    # N/(m/s)^2
    flapping=Field(_COEFFICIENT, None),              # N m/((m/s)(rad/s))
    rotor_radius=Field(Nullable(POSITIVE), None),    # m
    ground_effect=Field(BOOL, False),
    ground_effect_min_ratio=Field(number("a number > 0.25", lambda v: v > 0.25), 0.5),
    ground=Field(BOOL, False),                       # a ground plane in the model without ground effect
    ground_height=Field(NUMBER, 0.0),                # m
)
# `wind.turbulence` and each `wind.gusts` entry (planquad.scenario.wind_sources builds them).
TURBULENCE_MODELS = ("dryden", "von_karman")
TURBULENCE = Block(
    model=Field(one_of(*TURBULENCE_MODELS), "dryden"),
    severity=Field(one_of("light", "moderate", "severe"), "light"),
    intensity=Field(Nullable(numbers(2, NON_NEGATIVE, "numbers >= 0")), None),        # [σ_u, σ_w] m/s
    altitude=Field(POSITIVE, 10.0),                                                   # m
    scale_lengths=Field(Nullable(numbers(2, POSITIVE, "numbers > 0")), None),         # [L_u, L_w] m
    airspeed=Field(POSITIVE, 5.0),                                                    # m/s
    span=Field(Nullable(POSITIVE), None),                                             # m; None: 2·arm
    seed=Field(SEED, 0),
    sample_time=Field(number("a number >= 0.0001", lambda v: v >= 1e-4), 0.002),      # s
)

GUST = Block(
    type=Field(one_of("one_minus_cos"), "one_minus_cos"),
    amplitude=Field(PAIR),                                   # [v_X, v_Z] m/s at full gust
    start=Field(NON_NEGATIVE, 0.0),                          # s
    length=Field(Nullable(POSITIVE), None),                  # m, with airspeed
    airspeed=Field(Nullable(POSITIVE), None),                # m/s
    duration=Field(Nullable(POSITIVE), None),                # s, instead of length
    shape=Field(one_of("step", "pulse"), "step"),
    rate=Field(NUMBER, 0.0),                                 # rad/s, q_g at full gust
)


WIND = Block(
    mean=Field(PAIR, (0.0, 0.0)),                    # m/s [w_X, w_Z]
    profile=Field(Nullable(Block(speed=Field(NUMBER), height=Field(POSITIVE, 10.0),
                                 exponent=Field(NON_NEGATIVE, 1.0 / 7.0), min_height=Field(POSITIVE, 0.1))), None),
    series=Field(Nullable(Block(file=Field(FILE_PATH))), None),
    turbulence=Field(Nullable(TURBULENCE), None),
    gusts=Field(ListOf("a list of gusts (each a mapping: amplitude, start, length or duration, shape)", GUST), ()),
)

_ON_THE_REFERENCE = Leaf("'reference'", lambda value: value == "reference", lambda value: None)

SCENARIO = Block(
    name=Field(NAME, None),                   # None: the file's stem
    description=Field(string("a string"), ""),
    duration=Field(POSITIVE, 20.0),
    timestep=Field(number(f"a number >= {MIN_TIMESTEP:g} (s)", lambda v: v >= MIN_TIMESTEP), 0.001),
    integrator=Field(one_of("RK4", "Euler", "implicit", "implicitfast"), "RK4"),
    trajectory=Field(TRAJECTORY, None),       # None: Circle()
    model=Field(VEHICLE, ALL_DEFAULTS),
    plant=Field(PLANT, ALL_DEFAULTS),
    controller=Field(CONTROLLER, ALL_DEFAULTS),
    initial_state=Field(Either("'reference' or a list of 6 numbers",
                               (_ON_THE_REFERENCE, numbers(6, NUMBER, "numbers"))), None),   # None: on the reference
    abort=Field(Block(position_error=Field(POSITIVE, 10.0)), ALL_DEFAULTS),
    log=Field(FILE_PATH, None),               # None: logs/<name>.mcap
    model_file=Field(string("an MJCF file path", bool), None),   # None: models/planar_quad.xml
    sweep=Field(SWEEP, None),
    disturbances=Field(ListOf("a list of disturbances (each a mapping with a type)", DISTURBANCE), ()),
    sensors=Field(Nullable(SENSORS), None),   # None (or null, as estimator, aerodynamics, wind): the true state
    estimator=Field(Nullable(ESTIMATOR), None),
    aerodynamics=Field(Nullable(AERODYNAMICS), None),   # None: no aerodynamics (the paper's plant)
    wind=Field(Nullable(WIND), None),                   # None: still air
)
