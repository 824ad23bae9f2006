"""Scenario files: YAML text -> a validated, frozen `Scenario`.

The YAML is checked against planquad.scenario.schema; every problem becomes one
`ScenarioError` line, `FILE:LINE: field.path: expected ..., got ...`, with LINE
taken from the YAML node marks.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import pathlib
import re
import stat
from collections.abc import Mapping
from typing import TYPE_CHECKING

from planquad.avionics.estimator import EstimatorOptions
from planquad.avionics.sensors import Channel, Sensors
from planquad.controllers.tracking import Adaptation
from planquad.controllers.weights import LqrWeights
from planquad.errors import DesignError, Interrupted, ScenarioError
from planquad.factories import (NO_TRUST, Trust, load_factory, named_code, param_unexpected, params_refused,
                                require_consent)
from planquad.files import read_regular_file
from planquad.reference.protocol import UserTrajectory
from planquad.reference.shapes import Circle, FigureEight, Hover
from planquad.scenario import cost
from planquad.scenario.model import ControllerOptions, Scenario
from planquad.scenario.objects import class_path
from planquad.scenario.releases import refuse_newer_fields
from planquad.scenario.schema import INTEGRAL_WEIGHTS, SCENARIO, SWEEP, Fields, Problems, validate
from planquad.scenario.schema import TRAJECTORY_TYPES  # noqa: F401 (importable from here, as before)
from planquad.scenario.yaml_lines import MAX_BYTES, _load_yaml, _problem, note_read, read_yaml  # noqa: F401 (read_yaml: public here)
from planquad.sim.disturbances import Disturbances, Gust, RandomForce, RotorLoss, SensorNoise, WhiteForce, Wind
from planquad.vehicle.drag import RotorDrag
from planquad.vehicle.motor import Battery, Motor
from planquad.vehicle.params import Actuator, Vehicle
from planquad.version import (BEFORE_FIXED_SOLVE, BEFORE_HELD_NOISE, BEFORE_MPC_CONDENSED, BEFORE_MPC_DOUBLING,
                              BEFORE_MPC_FAST, BEFORE_WARNING_COUNT)

if TYPE_CHECKING:    # an annotation only: a scenario without a sweep never loads it (_sweep imports it)
    from planquad.scenario.sweep_spec import SweepSpec

MAX_STEPS = cost.MAX_STEPS
EMPTY: Mapping = {}      # never mutated (a dict: a Scenario must pickle, for Dask)
_TRAJECTORIES = {"hover": Hover, "circle": Circle, "figure_eight": FigureEight}
# "dryden": planquad.sim.turbulence.Dryden, imported where one is built (_disturbances)
_DISTURBANCES = {"wind": Wind, "gust": Gust, "random_force": RandomForce, "white_force": WhiteForce,
                 "sensor_noise": SensorNoise, "rotor_loss": RotorLoss}


# --- YAML with line numbers.

def _first_problem(problems: Problems, source: str, lines: dict[tuple, int]) -> ScenarioError:
    """The ScenarioError for the problem nearest the top of the file, counting the others."""
    def line_of(path):
        while path not in lines:   # a missing field: the line of the enclosing mapping
            path = path[:-1]
        return lines[path]

    problems = sorted(problems, key=lambda problem: line_of(problem[0]))   # stable: spec order on a line
    path, message = problems[0]
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return _problem(source, line_of(path), path, message + more)


_FIELD_FIRST = re.compile(r"([A-Za-z_]\w*)((?:\[\d+\])*): (.*)", re.DOTALL)


def _trajectory_field(shape: Fields, message: str) -> tuple[tuple, str]:
    """A waypoint reference's `times: expected …` as (("trajectory", "times"), "expected …"), so the
    error reads `trajectory.times: …` on that field's line; any other message stays the block's."""
    found = _FIELD_FIRST.fullmatch(message)
    if shape.get("type") not in ("waypoints", "rest_to_rest") or not found or found[1] not in shape:
        return ("trajectory",), message
    return ("trajectory", found[1], *map(int, re.findall(r"\d+", found[2]))), found[3]


def _multiple(steps: int, timestep: float) -> str:
    """The shortest decimal text of steps·timestep that the duration check takes (7.334, not 7.3340000000000005)."""
    for decimals in range(18):
        text = repr(round(steps * timestep, decimals))
        if abs(float(text) / timestep - steps) <= 1e-9 * steps:
            return text
    return repr(steps * timestep)


def _check_steps(spec: Fields, source: str, lines: dict[tuple, int]) -> None:
    """dm_control's rule: duration is a whole multiple of timestep, never rounded."""
    duration, timestep = spec["duration"], spec["timestep"]
    given = spec.keys_given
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
        near = sorted({_multiple(k, timestep) for k in (math.floor(ratio), math.ceil(ratio)) if k >= 1}, key=float)
        fix = (f"; e.g. duration {' or '.join(near)}" if blame == ("duration",) else
               "; choose a timestep the duration divides by")
        problem = (f"expected duration a whole multiple of timestep, "
                   f"got {duration!r} / {timestep!r} = {ratio:.10g} steps{fix}")
    elif spec["controller"]["gain_spacing"] < timestep:
        # Knots denser than the physics steps buy nothing and cost memory (1e-9 s: 15 GiB a block).
        blame, where = ("controller", "gain_spacing"), lines.get(("controller", "gain_spacing"), where)
        problem = (f"expected at least the timestep ({timestep:g} s), got {spec['controller']['gain_spacing']!r}")
    else:
        return
    raise _problem(source, where, blame, problem)


def _whole_steps(value: float, timestep: float) -> bool:
    ratio = value / timestep
    return abs(ratio - round(ratio)) <= 1e-9 * max(ratio, 1.0)


def _exact(value: float) -> str:
    """`value` short where that reads back as it (250), else in full (333.3333333333333, not 333.333,
    which the rate check refuses: a suggestion must be one the check takes)."""
    short = f"{value:g}"
    return short if float(short) == value else repr(value)


def _rate_problem(rate: float, timestep: float) -> str | None:
    """Why a rate (Hz) cannot be a sensor's or the controller's: the physics rate must divide by it."""
    physics = 1.0 / timestep
    if physics / rate > MAX_STEPS:      # a period past any run (1e-320 Hz: floor(inf), OverflowError)
        return (f"expected at least {physics / MAX_STEPS:g} Hz (a period of at most {MAX_STEPS} physics steps "
                f"of {timestep:g} s), got {rate:g} Hz")
    if rate > physics * (1 + 1e-9):
        return f"expected at most the physics rate {physics:g} Hz (timestep {timestep:g} s), got {rate:g} Hz"
    if not _whole_steps(1.0 / rate, timestep):
        near = sorted({physics / max(1, math.floor(physics / rate)), physics / math.ceil(physics / rate)})
        return (f"expected a rate the physics rate {physics:g} Hz divides by (e.g. "
                f"{' or '.join(_exact(r) for r in near)} Hz), got {rate:g} Hz")
    return None


def _estimator(block: Fields, timestep: float, legacy: bool, fail, *, numpy_solve: bool = False
               ) -> EstimatorOptions:
    """The `estimator:` block. `process_noise` (σ held per physics step) is what planquad 0.5.0 and
    earlier read: kept for their logs (legacy), refused in a new file with the density it means.
    numpy_solve: a log of planquad 0.6.0 or earlier (planquad.version.BEFORE_FIXED_SOLVE)."""
    settings = dict(block, numpy_solve=numpy_solve)
    if legacy:
        newer = block.keys_given - {"type", "process_noise", "initial_std"}
        if newer:
            raise fail(("estimator", sorted(newer)[0]), "not in a scenario of planquad 0.5.0 or earlier (it came "
                                                        "with 0.6.0)")
        if settings["process_noise"] is None:
            settings["process_noise"] = (0.1, 0.1, 0.1)       # 0.5.0's default
        settings["gyro_bias"] = False
        return EstimatorOptions(**settings)
    if settings["process_noise"] is not None:
        density = ", ".join(f"{sigma * sigma * timestep:.6g}" for sigma in settings["process_noise"])
        raise fail(("estimator", "process_noise"),
                   f"renamed in planquad 0.6.0: give process_noise_density: [{density}] (what σ held over each "
                   f"{timestep:g} s step meant: σ²·h, the white acceleration's spectral density in m²/s³, m²/s³, "
                   f"rad²/s³, which the filter discretises with its own step)")
    return EstimatorOptions(**settings)


def _flight_computer(spec: Fields, source: str, lines: dict, *, legacy: bool = False, numpy_solve: bool = False
                     ) -> tuple[Sensors, EstimatorOptions | None, str]:
    """The sensors, the estimator and the sampling the flight computer implies, each checked
    against the physics step: rates the physics rate divides by, delays of whole steps.
    legacy: a scenario of planquad 0.5.0 or earlier (its estimator's process_noise); numpy_solve:
    of 0.6.0 or earlier (its estimator's LAPACK solve)."""
    h, controller = spec["timestep"], spec["controller"]

    def fail(path: tuple, message: str) -> ScenarioError:
        return _problem(source, lines.get(path, lines.get(path[:1], 1)), path, message)

    if controller["rate"] is not None and (why := _rate_problem(controller["rate"], h)):
        raise fail(("controller", "rate"), why)
    if not _whole_steps(controller["delay"], h):
        steps = controller["delay"] / h
        near = sorted({_multiple(k, h) for k in (math.floor(steps), math.ceil(steps)) if k >= 0}, key=float)
        raise fail(("controller", "delay"), f"expected whole physics steps of {h:g} s, got "
                                            f"{controller['delay']!r} s ({steps:.6g} steps); e.g. delay "
                                            f"{' or '.join(near)}")
    channels = {}
    for name, channel in (spec["sensors"] or {}).items():
        if channel is None:
            continue
        if channel["rate"] is not None and (why := _rate_problem(channel["rate"], h)):
            raise fail(("sensors", name, "rate"), why)
        channels[name] = Channel(**channel)
    sensors = Sensors(**channels)
    estimator = None
    if spec["estimator"] is not None:
        if not sensors:
            raise fail(("estimator",), "an estimator needs sensors to fuse: add a sensors: block "
                                       "(position, attitude, rate)")
        estimator = _estimator(spec["estimator"], h, legacy, fail, numpy_solve=numpy_solve)
    if controller["gain"] == "discrete":
        for option in ("integral", "adaptation", "lag_compensation"):
            if controller[option] is not False:
                raise fail(("controller", option), "not with gain: discrete (the discrete design has no "
                                                   "integral, adaptation or lag compensation yet)")
        if controller["feedback"] != "lqr":
            raise fail(("controller", "gain"), "gain: discrete needs feedback: lqr")
        from planquad.controllers.discrete import MAX_DELAY_PERIODS

        period = h if controller["rate"] is None else 1.0 / controller["rate"]
        if controller["delay"] > MAX_DELAY_PERIODS * period * (1 + 1e-9):
            raise fail(("controller", "delay"), f"expected at most {MAX_DELAY_PERIODS} control periods "
                                                f"({MAX_DELAY_PERIODS * period:g} s at {1 / period:g} Hz) for gain: "
                                                f"discrete, got {controller['delay']!r} s")
    mpc = controller["type"] == "tracking" and controller["feedback"] == "mpc"
    if mpc:
        if controller["rate"] is None:
            raise fail(("controller", "feedback"), "mpc solves at the flight computer's rate: give "
                                                   "controller.rate (Hz), e.g. rate: 100")
        for option in ("integral", "adaptation", "lag_compensation"):
            if controller[option] is not False:
                raise fail(("controller", option), "not with feedback: mpc (the MPC has no integral, "
                                                   "adaptation or lag compensation)")
        for option, default in (("gain", "frozen"), ("feedforward", "inversion"), ("Qf", "zero")):
            if controller[option] != default:
                raise fail(("controller", option), "not with feedback: mpc (its model is the discrete "
                                                   "design along the inversion; its terminal cost the DARE's)")
        from planquad.controllers.discrete import MAX_DELAY_PERIODS

        period = 1.0 / controller["rate"]       # the MPC's model is the discrete design's (DiscreteGains)
        if controller["delay"] > MAX_DELAY_PERIODS * period * (1 + 1e-9):
            raise fail(("controller", "delay"), f"expected at most {MAX_DELAY_PERIODS} control periods "
                                                f"({MAX_DELAY_PERIODS * period:g} s at {1 / period:g} Hz) for feedback: "
                                                f"mpc, got {controller['delay']!r} s")
    else:
        for option in ("horizon", "thrust_rate_limit", "attitude_limit", "solver"):
            if option in controller.keys_given:
                raise fail(("controller", option), "only with feedback: mpc")
    on_board = (controller["rate"] is not None or controller["delay"] > 0 or bool(sensors)
                or estimator is not None or controller["gain"] == "discrete" or mpc)
    sampling = controller["sampling"]
    if on_board:
        if "sampling" in controller.keys_given and sampling == "continuous":
            raise fail(("controller", "sampling"), "a flight computer (controller.rate, controller.delay, "
                                                   "gain: discrete, sensors, estimator) holds its command over "
                                                   "physics steps: set sampling: step, or leave it out")
        sampling = "step"
    return sensors, estimator, sampling


class ObjectMissing(ScenarioError):
    """A scenario's text records a Python object (type: object) that no Python gave with it: a
    file cannot hold the object (exit 2)."""


def _given_object(kind: str, block: Fields, objects: Mapping, source: str, lines: dict):
    """The user's object an object block (or a factory block given as an object) records, its
    class checked against the record; ObjectMissing where the text came without it."""
    line = lines.get((kind,), 1)
    obj = objects.get(kind)
    recorded = block["class"] if block["type"] == "object" else block["factory"]
    if obj is None:
        if block["type"] == "python":
            return None                     # built by its factory
        digest = block["class_sha256"]
        raise ObjectMissing(f"{source}:{line}: {kind}: a Python object (class {recorded}, "
                            f"{'class source sha256 ' + digest[:12] + '…' if digest else 'no source recorded'}) "
                            f"that a file cannot hold; fly it from Python (planquad.fly(scenario, {kind}=obj), "
                            f"scenario.replace({kind}=obj)), or name a factory ({kind}: {{type: python, "
                            f"factory: 'module:name'}})")
    if class_path(type(obj)) != recorded:
        if block["type"] == "python":
            return None
        raise _problem(source, line, (kind, "class"), f"expected an object of class {recorded}, "
                                                      f"got one of {class_path(type(obj))}")
    return obj


def _trajectory(shape: Fields | None, duration: float, source: str, lines: dict,
                path: pathlib.Path | None, trust: Trust = NO_TRUST, objects: Mapping = EMPTY,
                at: tuple = ("trajectory",)):
    """The trajectory object of a validated `trajectory:` block (None: the default circle);
    objects["trajectory"]: the user's object the block records (planquad.scenario.objects);
    at: the block's field path (a retimed reference's is trajectory.reference)."""
    if shape is None:
        return Circle()
    if shape["type"] in ("object", "python") and \
            (given := _given_object("trajectory", shape, objects, source, lines)) is not None:
        trajectory = UserTrajectory(given, f"{class_path(type(given))} (a Python object)", by_identity=True)
        if not hasattr(trajectory, "t_end"):
            return trajectory
        if trajectory.t_end < duration - 1e-12 and not shape["hold_end"]:
            raise _problem(source, lines.get(("trajectory",), 1), ("trajectory",),
                           f"expected a trajectory lasting the run's {duration:g} s, got one ending "
                           f"at t = {trajectory.t_end:g} s (set hold_end: true to hold its last point)")
        return trajectory
    # Only the fields given: the others keep the trajectory class's own defaults.
    fields = shape.given(without={"type", "hold_end"})
    line = lines.get(("trajectory",), 1)
    try:
        # The waypoint, CSV and re-timed references' modules (numpy.polynomial with them) are
        # imported by the scenarios that fly one, not at every `planquad run`'s start.
        if shape["type"] == "waypoints":
            from planquad.reference.waypoints import MinimumSnap

            timed = "times" in fields
            limited = "max_speed" in fields or "max_acceleration" in fields
            if timed == limited or (limited and len(fields) - ("t0" in fields) != 3):
                raise ValueError("give either times, or both max_speed and max_acceleration")
            if timed and "t0" in fields:
                raise ValueError("t0 is for max_speed and max_acceleration: with times, the first time is t0")
            trajectory = (MinimumSnap(fields["points"], fields["times"]) if timed else
                          MinimumSnap.from_limits(fields["points"], max_speed=fields["max_speed"],
                                                  max_acceleration=fields["max_acceleration"],
                                                  t0=fields.get("t0", 0.0)))
        elif shape["type"] == "rest_to_rest":
            from planquad.reference.waypoints import RestToRest

            trajectory = RestToRest(**fields)
        elif shape["type"] == "retimed":     # planquad.reference.retime: the reference on a time map
            from planquad.reference.retime import Retimed, TimeMap

            time_map = TimeMap(shape["duration"], shape["rates"])
            if duration > time_map.duration + 1e-9:
                raise _problem(source, lines.get(("trajectory", "duration"), line), ("trajectory", "duration"),
                               f"expected at least the run's duration {duration:g} s (the time map covers "
                               f"0 to {time_map.duration:g} s), got {time_map.duration:g}")
            return Retimed(_trajectory(shape["reference"], time_map.span, source, lines, path, trust,
                                       at=("trajectory", "reference")), time_map)
        elif shape["type"] == "csv":
            from planquad.reference.waypoints import from_csv

            trajectory = from_csv(_named_file(path, fields["file"], (*at, "file"), source, lines, trust))
        elif shape["type"] == "python":   # the user's code runs here, with consent (docs/api.md, "Trust")
            factory = load_factory(shape["factory"], field="trajectory.factory", where=f"{source}:{line}",
                                   trust=trust)
            params = dict(shape["params"])
            refused = params_refused(factory, params)
            if refused is not None:
                raise _param_problem(source, lines, shape["factory"], *refused)
            try:
                made = factory(**params)
            except Interrupted:
                raise
            except TypeError as error:
                if (name := param_unexpected(error, params)) is None:
                    raise _problem(source, line, ("trajectory", "factory"), f"{shape['factory']}(**params) "
                                   f"raised TypeError: {error}") from None
                raise _param_problem(source, lines, shape["factory"], name,
                                     f"not a parameter of it ({error})") from None
            except BaseException as error:     # the user's code: SystemExit too is its failure
                raise _problem(source, line, ("trajectory", "factory"),
                               f"{shape['factory']}(**params) raised {type(error).__name__}: "
                               f"{error}") from None
            trajectory = UserTrajectory(made, f"{shape['factory']}({_show_params(shape['params'])})")
            if not hasattr(trajectory, "t_end"):
                return trajectory
        else:
            return _TRAJECTORIES[shape["type"]](**fields)
    except ValueError as error:
        path, message = _trajectory_field(shape, str(error))
        raise _problem(source, lines.get(path[:2], line), path, message) from None
    if trajectory.t_end < duration - 1e-12 and not shape["hold_end"]:
        raise _problem(source, line, ("trajectory",),
                       f"expected a trajectory lasting the run's {duration:g} s, got one ending "
                       f"at t = {trajectory.t_end:g} s (set hold_end: true to hold its last point)")
    return trajectory


# The options of the built-in law; a user's law (type: python) takes none of them.
TRACKING_OPTIONS = ("feedback", "feedforward", "gain", "Qf", "lag_compensation", "integral", "adaptation",
                    "Q", "R", "gain_spacing", "horizon", "thrust_rate_limit", "attitude_limit", "solver")


OBJECT_RECORD = ("class", "class_sha256", "description")    # type: object's fields


def _controller_options(controller: Fields, lag, source: str, lines: dict, sampling: str,
                        objects: Mapping = EMPTY, aerodynamics: Fields | None = None,
                        writer: str | None = None) -> ControllerOptions:
    """The `controller:` block as options, its kind's consistency checked; objects["controller"]:
    the user's object an object block records; writer: as parse_scenario's (the MPC's terminal
    cost as that release solved it, planquad.version.BEFORE_MPC_DOUBLING)."""
    def problem(field: str, message: str) -> ScenarioError:
        return _problem(source, lines.get(("controller", field), lines.get(("controller",), 1)),
                        ("controller", field), message)

    if controller["type"] != "object":
        for field in OBJECT_RECORD:
            if field in controller.keys_given:
                raise problem(field, "only for a controller given as a Python object (type: object)")
    if controller["type"] == "object":
        if controller["class"] is None:
            raise problem("class", "a controller given as a Python object records its class 'module:Name'")
        for field in ("factory", *TRACKING_OPTIONS):
            if field in controller.keys_given:
                raise problem(field, "not for a controller given as a Python object (type: object): "
                                     "set it on the object")
        _given_object("controller", controller, objects, source, lines)
        return ControllerOptions(type="object", params=dict(controller["params"]), sampling=sampling,
                                 rate=controller["rate"], delay=controller["delay"])
    if controller["type"] == "python":
        if controller["factory"] is None:
            raise problem("factory", "a python controller needs its factory 'package.module:name'")
        foreign = [k for k in TRACKING_OPTIONS if k in controller.keys_given]
        if foreign:
            raise problem(foreign[0], "an option of the built-in law (type: tracking), not of a python "
                                      "controller: pass it to your factory in params")
        return ControllerOptions(type="python", factory=controller["factory"],
                                 params=dict(controller["params"]), sampling=sampling,
                                 rate=controller["rate"], delay=controller["delay"])
    for field in ("factory", "params"):
        if field in controller.keys_given:
            raise problem(field, "only for a python controller (type: python)")
    drag = None
    if controller["feedforward"] == "drag_aware":
        if controller["feedback"] == "mpc":
            raise problem("feedforward", "drag_aware is for feedback: lqr (the MPC plans on eq. (5)'s "
                                         "linearisation): use feedforward: inversion with the MPC")
        if controller["gain"] not in ("frozen", "hover"):
            raise problem("gain", f"expected frozen or hover with feedforward: drag_aware (the gains "
                                  f"linearised with rotor drag), got {controller['gain']}")
        motor = _actuator(lag, source, lines) if lag is not None else None
        drag = feedforward_drag(aerodynamics, source, lines,
                                motor_k_t=motor.thrust_coefficient if isinstance(motor, Motor) else None)
    if writer in BEFORE_MPC_FAST and "solver" in controller.keys_given:
        raise problem("solver", f"came with planquad 0.8.0: a log naming planquad {writer} as its writer "
                                f"cannot hold it")
    mpc = None
    if controller["feedback"] == "mpc":
        from planquad.controllers.mpc_options import MpcOptions     # only an MPC scenario loads it

        mpc = MpcOptions(horizon=int(controller["horizon"]), thrust_rate_limit=controller["thrust_rate_limit"],
                         attitude_limit=controller["attitude_limit"],
                         terminal="scipy" if writer in BEFORE_MPC_DOUBLING else "doubling",
                         formulation="sparse" if writer in BEFORE_MPC_CONDENSED else "condensed",
                         solver=None if writer in BEFORE_MPC_FAST else controller["solver"])
    return ControllerOptions(
        feedforward=controller["feedforward"], drag=drag, gain=controller["gain"], Qf=controller["Qf"],
        lag_compensation=_lag(controller["lag_compensation"], lag, source, lines),
        integral=_integral(controller["integral"]), adaptation=_adaptation(controller["adaptation"]),
        sampling=sampling, rate=controller["rate"], delay=controller["delay"], mpc=mpc)


def feedforward_drag(aerodynamics: Mapping | None, source: str, lines: dict, *,
                     motor_k_t: float | None = None) -> RotorDrag:
    """The rotor drag the drag-aware feedforward inverts: the `aerodynamics:` block's rotor_drag k_d,
    induced_drag k_z and thrust_coefficient k_T, a preset's where the block does not give them
    (planquad.sim.aero.PRESETS), the motors' k_T with motors (motor_k_t); ScenarioError (exit 2)
    naming the missing field and the fix."""
    from planquad.sim.aero import PRESETS

    if aerodynamics is None:
        raise _problem(source, lines.get(("controller", "feedforward"), lines.get(("controller",), 1)),
                       ("controller", "feedforward"), "drag_aware inverts the rotor drag: give an "
                       "aerodynamics: block (preset: crazyflie, or rotor_drag, induced_drag, thrust_coefficient)")
    values = dict(PRESETS[aerodynamics["preset"]]) if aerodynamics["preset"] is not None else {}
    values.update({k: v for k, v in aerodynamics.items() if v is not None})
    if motor_k_t is not None:
        values["thrust_coefficient"] = _motor_thrust_coefficient(aerodynamics, motor_k_t, source, lines)
    for name in ("rotor_drag", "thrust_coefficient"):
        if name not in values:
            path = ("aerodynamics", name)
            raise _problem(source, lines.get(path, lines.get(path[:1], 1)), path,
                           "controller.feedforward: drag_aware needs it: give it, or a preset")
    return RotorDrag(k_d=values["rotor_drag"], k_z=values.get("induced_drag", 0.0),
                     thrust_coefficient=values["thrust_coefficient"])


def _param_problem(source: str, lines: dict, factory: str, name: str | None, why: str) -> ScenarioError:
    """trajectory.params.NAME (or trajectory.params) refused, at its line: bad input (exit 2)."""
    path = ("trajectory", "params", name) if name else ("trajectory", "params")
    line = lines.get(path, lines.get(path[:2], lines.get(("trajectory",), 1)))
    return _problem(source, line, path, f"{why.replace('of it', f'of {factory}', 1)}; fix the name or remove it")


def _show_params(params) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in dict(params).items())


def _lag(option: bool | Fields, plant_lag: Fields | None, source, lines) -> Actuator | None:
    """`lag_compensation: true` inverts the plant's lag as the controller's belief; a mapping gives its own."""
    if option is False:
        return None
    if option is True:
        if plant_lag is not None and plant_lag["model"] == "motor":
            # The plant's motors as the controller's belief: their exact inversion along the
            # reference (planquad.controllers.tracking.motor_feedforward).
            return _actuator(plant_lag, source, lines)
        if plant_lag is None or plant_lag["time_constant"] is None:
            raise _problem(source, lines.get(("controller", "lag_compensation"), 1),
                           ("controller", "lag_compensation"),
                           "expected a plant.actuator.time_constant to compensate, or a mapping "
                           "{time_constant, gain}, got true with no lag")
        return Actuator(time_constant=plant_lag["time_constant"], gain=plant_lag["gain"])
    return Actuator(time_constant=option["time_constant"], gain=option["gain"])


def _actuator(block: Fields, source: str, lines: dict) -> Actuator | Motor:
    """`plant.actuator` as the paper's lag (model: lag, the default) or motors with a speed."""
    settings = {key: value for key, value in block.items() if key != "model"}
    try:
        if block["model"] != "motor":
            return Actuator(**settings)
        battery = settings.pop("battery")
        return Motor(**settings, battery=None if battery is None else Battery(**battery))
    except ValueError as error:
        path, message = ("plant", "actuator"), str(error)
        if (named := re.match(r"actuator\.([\w.]+): (.*)", message, re.S)) is not None:   # the field's line
            path, message = (*path, *named[1].split(".")), named[2]
        else:
            message = message.removeprefix("actuator").removeprefix(": ")
        raise _problem(source, lines.get(path, lines.get(path[:2], lines.get(path[:1], 1))), path,
                       message) from None


def _integral(option: bool | Fields) -> tuple[float, float] | None:
    """The LQI weights: None when off, the defaults for `true`, else the block's."""
    if option is False:
        return None
    return INTEGRAL_WEIGHTS if option is True else option["weights"]


def _adaptation(option: bool | Fields) -> Adaptation | None:
    """The thrust-channel MRAC: None when off, the default rates for `true`, else the block's."""
    if option is False:
        return None
    return Adaptation() if option is True else Adaptation(option["rates"], dg_fraction=option["gravity_bound"])


def _sweep(block: Fields | None, source: str, lines: dict) -> SweepSpec | None:
    """The sweep block as a SweepSpec; its consistency errors carry the block's line."""
    if block is None:
        return None
    from planquad.scenario.sweep_spec import SweepSpec, is_seed_path   # a scenario without a sweep never loads it

    for field, values in block["grid"].items():
        if is_seed_path(field) and any(abs(v) > 2**53 for v in values):
            # the grid is a table of floats: a seed beyond 2^53 would be flown as another one
            raise ScenarioError(f"{source}:{lines.get(('sweep',), 1)}: sweep.grid.{field}: expected seeds within "
                                f"2^53 (9007199254740992, whole numbers a float holds exactly)")
    try:
        return SweepSpec(samples=block["samples"], seed=block["seed"],
                         vary=tuple((field, kind, *bounds) for field, distribution in block["vary"].items()
                                    for kind, bounds in distribution.items()),
                         grid=tuple((field, tuple(float(v) for v in values))
                                    for field, values in block["grid"].items()))
    except ScenarioError as error:
        raise ScenarioError(f"{source}:{lines.get(('sweep',), 1)}: {error}") from None


def sweep_spec_from(block, *, source: str) -> SweepSpec:
    """A `sweep:` block given as data (a mapping, as the file writes it) as a SweepSpec."""
    fields, problems = validate(SWEEP, block)
    if problems:
        raise _first_problem([(("sweep", *path), message) for path, message in problems], source, {(): 1})
    return _sweep(fields, source, {})


def _disturbances(items: tuple[Fields, ...], timestep: float, source: str, lines: dict, *,
                  legacy: bool = False) -> Disturbances:
    """The validated `disturbances:` list as Disturbances, each by its type; what a
    disturbance's own checks refuse (a Dryden filter that cannot be discretised) with its line.
    legacy: as planquad 0.5.0 and earlier flew them (a white_force not held at a step's last stage)."""
    def build(i, item):
        settings = {key: value for key, value in item.items() if key != "type"}
        if settings.get("hold", 0) is None:    # white_force: a draw per physics step
            settings["hold"] = timestep
        if item["type"] == "white_force":
            settings["held_in_step"] = not legacy
        if "rotor" in settings:   # checked as a number (1 or 2), used as an index
            settings["rotor"] = int(settings["rotor"])
        if item["type"] == "dryden":
            from planquad.sim.turbulence import Dryden as kind
        else:
            kind = _DISTURBANCES[item["type"]]
        try:
            return kind(**settings)
        except ValueError as error:
            path = ("disturbances", i)
            raise _problem(source, lines.get(path, lines.get(path[:1], 1)), path, str(error)) from None
    return Disturbances(tuple(build(i, item) for i, item in enumerate(items)))


def _motor_thrust_coefficient(block: Mapping, motor_k_t: float, source: str, lines: dict) -> float:
    """With motors the rotor speeds are the motors' state and their k_T the one thrust coefficient:
    an `aerodynamics.thrust_coefficient` given beside them must be the same number."""
    given = block.get("thrust_coefficient")
    if given is not None and given != motor_k_t:
        path = ("aerodynamics", "thrust_coefficient")
        raise _problem(source, lines.get(path, lines.get(path[:1], 1)), path,
                       f"{given:g} differs from plant.actuator.thrust_coefficient {motor_k_t:g}: with motors "
                       f"the rotors' k_T is the motors'; leave it out here, or give the same value")
    return motor_k_t


def _air(spec: Fields, plant: Vehicle, source: str, lines: dict, path: pathlib.Path | None,
         motor_k_t: float | None = None, trust: Trust = NO_TRUST):
    """The `aerodynamics:` and `wind:` blocks as a planquad.sim.air.Air, or None without them;
    motor_k_t: the motors' thrust coefficient, with motors (the aerodynamics' then)."""
    block, wind = spec["aerodynamics"], spec["wind"]

    def problem(field_path, message):
        return _problem(source, lines.get(field_path, lines.get(field_path[:1], 1)), field_path, message)

    if block is None:
        if wind is not None:
            raise problem(("wind",), "the wind acts on the vehicle through its aerodynamics: add an "
                                     "aerodynamics: block (e.g. preset: half_kg)")
        return None
    # Imported by the scenarios with aerodynamics only (a run without them never loads these four).
    from planquad.scenario.wind_sources import gust_from_fields, turbulence_from_fields
    from planquad.sim import aero as aero_model
    from planquad.sim.air import Air, read_series

    values = dict(aero_model.PRESETS[block["preset"]]) if block["preset"] is not None else {}
    values.update({k: v for k, v in block.items() if k in (*aero_model.TERMS, "thrust_coefficient", "rotor_radius")
                   and v is not None})
    if motor_k_t is not None:
        values["thrust_coefficient"] = _motor_thrust_coefficient(block, motor_k_t, source, lines)
    if any(values.get(k, 0.0) for k in ("rotor_drag", "induced_drag", "flapping")) and \
            "thrust_coefficient" not in values:
        raise problem(("aerodynamics", "thrust_coefficient"), "required by rotor_drag, induced_drag and "
                      "flapping (the rotor speed is sqrt(thrust / thrust_coefficient)): give it, or a preset")
    if block["ground_effect"] and "rotor_radius" not in values:
        raise problem(("aerodynamics", "rotor_radius"), "required by ground_effect: give it (m), or a preset")
    values.setdefault("parasitic_drag", (0.0, 0.0))
    try:
        params = aero_model.AeroParams(arm=plant.arm, ground_effect=block["ground_effect"],
                                       ground_height=block["ground_height"],
                                       ground_effect_min_ratio=block["ground_effect_min_ratio"],
                                       **{k: tuple(v) if isinstance(v, (list, tuple)) else v
                                          for k, v in values.items()})
    except ValueError as error:
        raise problem(("aerodynamics",), str(error)) from None
    if wind is None:
        return Air(params, ground=block["ground"] or block["ground_effect"])
    profile = wind["profile"]
    mean = aero_model.MeanWind(mean=tuple(wind["mean"]), profile=profile is not None,
                               ground_height=block["ground_height"],
                               **({} if profile is None else dict(profile)))
    sources = []
    if wind["series"] is not None:
        file = _named_file(path, wind["series"]["file"], ("wind", "series", "file"), source, lines, trust)
        try:
            sources.append(read_series(file))
        except ValueError as error:
            if str(error).startswith("cannot read"):    # no line of the CSV to name: the scenario's
                raise problem(("wind", "series", "file"), f"{file}: {error}") from None
            raise ScenarioError(f"{file}:{error}") from None
        except ScenarioError as error:
            raise problem(("wind", "series", "file"), str(error)) from None
    if wind["turbulence"] is not None:
        sources.append(turbulence_from_fields(wind["turbulence"], span=2 * plant.arm, source=source, lines=lines))
    sources.extend(gust_from_fields(gust, ("wind", "gusts", i), source=source, lines=lines)
                   for i, gust in enumerate(wind["gusts"]))
    return Air(params, mean, tuple(sources), ground=block["ground"] or block["ground_effect"])


def _named_file(path: pathlib.Path | None, file: str | None, field: tuple, source: str, lines: dict,
                trust: Trust) -> pathlib.Path | None:
    """A file the scenario names, relative to the scenario's folder (the working one for text),
    confined to that folder and below (links followed) unless the user allowed another one
    (--allow-files DIR, allow_files=: Trust.folders): a scenario from someone else never makes
    planquad read /etc/passwd or ../../secret. ScenarioError naming the field otherwise."""
    if file is None:
        return None
    folder = path.parent if path is not None else pathlib.Path(".")
    named = folder / file
    try:
        allowed = trust.allows_file(named, folder)
    except (OSError, RuntimeError, ValueError):       # a link loop, a NUL: not a file it may read
        allowed = False
    if not allowed:
        from planquad.printable import printable

        raise _problem(source, lines.get(field, lines.get(field[:1], 1)), field,
                       f"{printable(file, 120)!s} lies outside the scenario's folder "
                       f"({printable(str(folder), 120)}); a scenario reads files in its own folder and below "
                       f"only: move the file there, or allow its folder with --allow-files DIR "
                       f"(allow_files= in Python)")
    if not named.exists():   # said here, with the field and its line, not as the reader's OSError
        from planquad.printable import printable

        what = {"model_file": "model file", "wind": "wind series file"}.get(field[0], "waypoint CSV file")
        raise _problem(source, lines.get(field, lines.get(field[:1], 1)), field,
                       f"no such {what}: {printable(str(named), 120)!s} (a scenario names its files "
                       f"relative to its own folder)")
    return named




# What planquad before 0.3.0 flew when a scenario gave no Q or R (its logs replay with them).
LEGACY_WEIGHTS = {"Q": [10.0] * 6, "R": [1.0, 1.0]}    # as YAML data
LEGACY_ADAPTATION_RATES = (2.0, 0.1, 2.0)                # and `adaptation: true`


def parse_scenario(text: str, *, source: str, defaults: Vehicle,
                   path: pathlib.Path | None = None, legacy_weights: bool = False,
                   trust: Trust = NO_TRUST, writer: str | None = None) -> Scenario:
    """Validate scenario YAML into a Scenario. `defaults` is the MJCF vehicle; `path` gives the default name;
    legacy_weights: omitted Q and R take planquad 0.1/0.2's Q = 10·I, R = I (not Bryson's), and
    `adaptation: true` its rates; trust: the modules the text may name (planquad.factories);
    writer: the release whose log the text comes from (None: this one), for what its fields
    meant then (planquad.version.BEFORE_HELD_NOISE).

    Raises ScenarioError, one line, for the first problem in the file.
    """
    data, lines = _load_yaml(text, source)
    note_read(text, data)      # what overrides reads of this text (require_described), not read twice
    if legacy_weights and isinstance(data, dict) and isinstance(data.get("controller", {}), dict) \
            and data.get("controller", {}).get("type", "tracking") == "tracking":
        controller = {**LEGACY_WEIGHTS, **(data.get("controller") or {})}
        if controller.get("adaptation") is True:      # 0.1/0.2's default rates
            controller["adaptation"] = {"rates": list(LEGACY_ADAPTATION_RATES)}
        data = {**data, "controller": controller}
    return scenario_from_data(data, text=text, source=source, defaults=defaults, path=path, lines=lines,
                              trust=trust, writer=writer)


def scenario_from_data(data, *, text: str, source: str, defaults: Vehicle, path: pathlib.Path | None = None,
                       lines: dict[tuple, int] | None = None, trust: Trust = NO_TRUST,
                       objects: Mapping = EMPTY, writer: str | None = None) -> Scenario:
    """parse_scenario for a document already read (plain YAML data), whose text is `text`:
    the scenario editor's way in (planquad.scenario.overrides), with no YAML to scan again.
    `lines`: field path -> line, for the messages (None: every problem on line 1). trust: the
    modules it may name as factories; any other is refused here, before anything is imported
    (planquad.factories.require_consent), and the Scenario keeps the consent for its variants.
    objects: the user's Python objects its text records by `type: object` (or as a factory
    block) for "trajectory" and "controller" (planquad.scenario.objects); kept on the Scenario.
    writer: as parse_scenario's (kept for the variants the Scenario's reader makes)."""
    read_lines, lines = lines, {(): 1} if lines is None else lines
    spec, problems = validate(SCENARIO, data)
    if problems:
        raise _first_problem(problems, source, lines)
    trust = require_consent(named_code(data), trust, source=source, lines=lines)
    _check_steps(spec, source, lines)
    over = cost.problems(spec)      # counted from the fields, before anything is built
    if over:
        raise _first_problem(over, source, lines)

    if writer in BEFORE_HELD_NOISE:
        _came_with_0_6(spec, source, lines)
    refuse_newer_fields(data, writer, source, lines)    # a newer log relabelled an older release's
    name = spec["name"] if spec["name"] is not None else (path.stem if path else "scenario")
    # Vehicle fields fall back one by one: the model's to the MJCF's, the plant's to the model's.
    model = dataclasses.replace(defaults, **spec["model"].given())
    plant = dataclasses.replace(model, **spec["plant"].given(without={"actuator"}))
    _check_simulable(plant, spec, source, lines)
    lag, controller = spec["plant"]["actuator"], spec["controller"]
    legacy = writer in BEFORE_HELD_NOISE
    sensors, estimator, sampling = _flight_computer(spec, source, lines, legacy=legacy,
                                                    numpy_solve=writer in BEFORE_FIXED_SOLVE)
    objects = _objects_used(spec, objects)
    trajectory = _trajectory(spec["trajectory"], spec["duration"], source, lines, path, trust, objects)
    derived = None
    if controller["type"] == "object":
        # A law given as an object uses no LQR weights: none are designed (Bryson's costs ~20 ms a
        # sample in a sweep); placeholders that nothing reads while the object flies.
        weights = LqrWeights(Q=tuple(LEGACY_WEIGHTS["Q"]), R=tuple(LEGACY_WEIGHTS["R"]))
    elif controller["Q"] is None or controller["R"] is None:
        from planquad.controllers.bryson import derived_weights

        built = None if lag is None else _actuator(lag, source, lines)
        rotors = {} if built is None else {"thrust_max": built.thrust_max, "time_constant": built.time_constant}
        try:
            derived = derived_weights(trajectory, model, duration=spec["duration"], timestep=spec["timestep"],
                                      thrust_max=rotors.get("thrust_max"), lag=rotors.get("time_constant"),
                                      Q=controller["Q"], R=controller["R"])
        except DesignError as error:
            raise _problem(source, lines.get(("controller",), 1), ("controller", "Q"),
                           f"Bryson's weights for this vehicle cannot be designed ({error}); give Q and R") from None
        weights = derived.weights
    else:
        weights = LqrWeights(Q=controller["Q"], R=controller["R"])
    actuator = None if lag is None else _actuator(lag, source, lines)
    return Scenario(
        name=name, description=spec["description"], duration=spec["duration"],
        timestep=spec["timestep"], integrator=spec["integrator"],
        trajectory=trajectory,
        model=model, plant=plant,
        actuator=actuator,
        feedback=controller["feedback"],
        controller=_controller_options(controller, lag, source, lines, sampling, objects,
                                       aerodynamics=spec["aerodynamics"], writer=writer),
        sensors=sensors, estimator=estimator,
        weights=weights, derived_weights=derived,
        gain_spacing=controller["gain_spacing"], initial_state=spec["initial_state"],
        abort_position_error=spec["abort"]["position_error"],
        log=pathlib.Path(spec["log"] if spec["log"] is not None else f"logs/{name}.mcap"),
        source=source, text=text, path=path, sweep=_sweep(spec["sweep"], source, lines),
        disturbances=dataclasses.replace(_disturbances(spec["disturbances"], spec["timestep"], source, lines, legacy=legacy),
                                         air=_air(spec, plant, source, lines, path, trust=trust, motor_k_t=(
                                             actuator.thrust_coefficient if isinstance(actuator, Motor) else None))),
        model_file=_named_file(path, spec["model_file"], ("model_file",), source, lines, trust),
        warning_field=0 if writer in BEFORE_WARNING_COUNT else 1,
        # planquad.scenario.overrides reads variants (an old log's as its release meant them)
        defaults=defaults, reader=(functools.partial(scenario_from_data, writer=writer)
                                   if legacy or writer in BEFORE_MPC_FAST or writer in BEFORE_WARNING_COUNT
                                   else scenario_from_data),
        trust=trust, objects=objects, lines=read_lines)


MIN_BODY_VALUE = 1e-15    # MuJoCo's mjMINVAL: its compiler refuses a moving body's mass or inertia below it


def _check_simulable(plant: Vehicle, spec: Fields, source: str, lines: dict) -> None:
    """The plant's mass and inertia MuJoCo can simulate, refused naming the scenario's field that
    gave them (plant.mass, or model.mass it fell back to), not the package's MJCF line."""
    for name in ("mass", "inertia"):
        value = getattr(plant, name)
        if value > MIN_BODY_VALUE:
            continue
        given = [block for block in ("plant", "model") if name in spec[block].keys_given]
        path = (given[0], name) if given else ("model_file",)
        raise _problem(source, lines.get(path, lines.get(path[:1], 1)), path,
                       f"expected {name} above {MIN_BODY_VALUE:g} (MuJoCo simulates no lighter moving body), "
                       f"got {value!r}" + ("" if given else " from the model file"))


def _came_with_0_6(spec: Fields, source: str, lines: dict) -> None:
    """A log naming planquad 0.5.0 or earlier as its writer cannot hold what came with 0.6.0 (the
    aerodynamics and the wind, motors with a speed, the drag-aware feedforward, the MPC, the
    retimed reference): a scenario of such a log that names one is refused, or a 0.6.0 log
    relabelled 0.5.0 would verify 'as planquad 0.5.0 wrote it'."""
    controller, actuator, trajectory = spec["controller"], spec["plant"]["actuator"], spec["trajectory"]
    newer = [(path, what) for path, what, given in (
        (("wind",), "wind:", spec["wind"] is not None),
        (("controller", "feedforward"), "feedforward: drag_aware", controller["feedforward"] == "drag_aware"),
        (("aerodynamics",), "aerodynamics:", spec["aerodynamics"] is not None),
        (("plant", "actuator", "model"), "model: motor", actuator is not None and actuator["model"] == "motor"),
        (("controller", "feedback"), "feedback: mpc", controller["feedback"] == "mpc"),
        (("trajectory", "type"), "type: retimed", trajectory is not None and trajectory["type"] == "retimed"),
    ) if given]
    if newer:
        path, what = newer[0]
        raise _problem(source, lines.get(path, lines.get(path[:1], 1)), path,
                       f"{what} is not in a scenario of planquad 0.5.0 or earlier (it came with 0.6.0): a log "
                       f"naming such a release as its writer cannot hold it")


def _objects_used(spec: Fields, objects: Mapping) -> Mapping:
    """The objects the validated text records: one per block whose type is object or python (a
    factory block given as an object); the others are dropped (a block that names no object)."""
    kept = {kind: objects[kind] for kind in ("trajectory", "controller")
            if kind in objects and spec[kind] is not None and spec[kind]["type"] in ("object", "python")}
    return kept


def _is_run_log(file: pathlib.Path) -> bool:
    """Whether `file` is a regular file that starts with MCAP's magic (a log given where a scenario
    goes). Opened without blocking and checked regular on its descriptor: a FIFO never hangs it."""
    from planquad.logs.format import MAGIC

    try:
        handle = os.open(file, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return False             # missing, a folder, unreadable: the read below words it
    try:
        return stat.S_ISREG(os.fstat(handle).st_mode) and os.read(handle, len(MAGIC)) == MAGIC
    except OSError:
        return False
    finally:
        os.close(handle)


def load_scenario(path: str | os.PathLike, *, defaults: Vehicle, trust: Trust = NO_TRUST) -> Scenario:
    """Read and validate a scenario file; every failure is a one-line ScenarioError."""
    source, file = os.fspath(path), pathlib.Path(path)
    if _is_run_log(file):        # before the size limit, which a log passes ('expected at most ... bytes')
        raise ScenarioError(f"{source}: a run log (MCAP), not a scenario file: its scenario is the log's "
                            f"attachment scenario.yaml (docs/log-format.md); planquad replay {source} "
                            f"describes the run, --verify re-simulates it")
    try:
        raw = read_regular_file(file, MAX_BYTES, what="scenario file")   # bytes: `text` keeps the line endings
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
    return parse_scenario(text, source=source, defaults=defaults, path=file, trust=trust)


def load_resolved(path: str | os.PathLike, *, trust: Trust = NO_TRUST) -> Scenario:
    """The scenario with its model's defaults: the shipped MJCF's, or its own `model_file`'s.
    trust: the modules it may name (planquad.factories.Trust; none by default)."""
    from planquad.sim.plant import default_vehicle   # compiles the MJCF: mujoco

    scenario = load_scenario(path, defaults=default_vehicle(), trust=trust)
    if scenario.model_file is not None:
        scenario = load_scenario(path, defaults=default_vehicle(scenario.model_file), trust=trust)
    return scenario
