"""From a Scenario to what the engines fly: the plant, the law, the initial state.

The one place that reads the scenario's controller options and builds objects
from them; every experiment (run, compare, sweep, replay) assembles here.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from planquad.controllers.riccati import lqr_gains, solve_care
from planquad.controllers.schedule import ConstantGain, GainSchedule
from planquad.controllers.tracking import TrackingLaw
from planquad.errors import ControllerError, Interrupted, PlanquadError, ScenarioError
from planquad.factories import load_factory, param_unexpected, params_refused
from planquad.printable import printable
from planquad.reference.inversion import reference_from_flat, state_from_flat
from planquad.scenario.model import Scenario
from planquad.sim.plant import MODEL_PATH, Plant, build_plant
from planquad.vehicle.drag import jacobians_with_drag
from planquad.vehicle.dynamics import jacobians

if TYPE_CHECKING:
    from planquad.controllers.python_law import PythonLaw


def law_for(scenario: Scenario, controller=None):
    """The scenario's law: the paper's by default, one of its options, or a user's controller
    (`controller`, an object of planquad.controllers.protocol; or the scenario's
    `controller: {type: python, factory}`, built here by factory(scenario, **params)); run as a
    flight computer (planquad.avionics) when the scenario sets a rate, a delay, sensors or an
    estimator."""
    law = _law(scenario, controller)
    board = scenario.flight_computer
    if board is None:
        return law
    from planquad.avionics.flight_computer import FlightComputer

    # The discrete design's gains on the commands in flight (the built-in law only).
    discrete = controller is None and scenario.controller.type == "tracking" and scenario.controller.gain == "discrete"
    return FlightComputer(law, board, timestep=scenario.timestep, sensors=scenario.sensors,
                          past_gains=law.gains if discrete else None)


def feedforward_inversion(scenario: Scenario):
    """The drag-aware inversion the scenario's law uses (controller.feedforward: drag_aware, the
    nominal model with the rotor drag of `aerodynamics:`), or None: the paper's (eqs. 11, 17, 20)."""
    options = scenario.controller
    if options.type != "tracking" or options.feedforward != "drag_aware":
        return None
    from planquad.reference.inversion_drag import DragAwareInversion

    return DragAwareInversion(scenario.model, options.drag)


def _law(scenario: Scenario, controller=None):
    options = scenario.controller
    if controller is not None or options.type in ("python", "object"):
        return python_law_for(scenario, controller)
    if scenario.feedback == "mpc":
        from planquad.controllers.mpc import MpcLaw         # scipy.sparse, osqp: only here

        board = scenario.flight_computer
        return MpcLaw(scenario.trajectory, scenario.model, scenario.weights, options.mpc,
                      timestep=scenario.timestep, divisor=board.divisor, delay_steps=board.delay_steps,
                      spacing=scenario.gain_spacing)
    inversion = feedforward_inversion(scenario)
    gains = None
    if scenario.feedback == "lqr":
        if options.gain == "frozen":
            gains = GainSchedule(scenario.trajectory, scenario.model, scenario.weights,
                                 spacing=scenario.gain_spacing, integral=options.integral,
                                 inversion=inversion, horizon=scenario.duration)
        elif options.gain == "discrete":
            from planquad.controllers.discrete import DiscreteGains
            period = scenario.timestep * (scenario.flight_computer.divisor)
            gains = DiscreteGains(scenario.trajectory, scenario.model, scenario.weights, period=period,
                                  delay=scenario.controller.delay, spacing=scenario.gain_spacing)
        elif options.gain == "hover":
            hover = np.zeros((1, 6))
            weight = np.array([[scenario.model.mass * scenario.model.gravity, 0.0]])
            A, B = (jacobians(hover, weight, scenario.model) if inversion is None else
                    jacobians_with_drag(hover, weight, scenario.model, inversion.drag))
            gains = ConstantGain(lqr_gains(A, B, scenario.weights.Q_matrix, scenario.weights.R_matrix)[0])
        else:
            from planquad.controllers.finite_horizon import FiniteHorizonGains   # scipy: only here
            gains = FiniteHorizonGains(scenario.trajectory, scenario.model, scenario.weights, t0=0.0,
                                       tf=scenario.duration, Qf=_terminal_weight(scenario))
    adaptive = scenario.feedback == "lqr" and options.adaptation is not None
    return TrackingLaw(scenario.trajectory, scenario.model, gains, feedforward=options.feedforward,
                       lag=options.lag_compensation, adaptation=options.adaptation if adaptive else None,
                       r=scenario.weights.R, inversion=inversion)


def python_law_for(scenario: Scenario, controller=None) -> PythonLaw:
    """A user's controller as a law: the object given, the one the scenario carries (given in
    Python: scenario.objects), or the one the scenario's factory builds (its module imported
    here, with the scenario's consent: docs/api.md, "Trust")."""
    options = scenario.controller
    factory = options.factory if options.type == "python" else None
    if controller is None:
        controller = scenario.objects.get("controller")
    if controller is None:
        make = load_factory(options.factory, field="controller.factory", where=scenario.source,
                            trust=scenario.trust)
        refuse_params(make, options.params, scenario, options.factory, ("scenario",))
        try:
            controller = make(scenario, **options.params)
        except Interrupted:
            raise
        except TypeError as error:          # a parameter the class behind the factory does not take
            raise unknown_param(error, options.params, scenario, options.factory) or ControllerError(
                f"controller {options.factory}: its factory raised TypeError: {error}") from error
        except BaseException as error:      # the user's code (SystemExit too: a failure, not an exit)
            raise ControllerError(f"controller {options.factory}: its factory raised "
                                  f"{type(error).__name__}: {error}") from error
    from planquad.controllers.compiled import CompiledLaw, is_compiled
    from planquad.controllers.python_law import PythonLaw   # here: the built-in law's runs never load it

    kind = CompiledLaw if is_compiled(controller) else PythonLaw     # compiled: native paths too
    return kind(controller, scenario.trajectory, scenario.model, factory=factory,
                as_object=options.type == "object")


def refuse_params(make, params: dict, scenario: Scenario, factory: str, leading: tuple[str, ...]) -> None:
    """ScenarioError (bad input, exit 2) `FILE:LINE: controller.params.NAME: ...` for params the
    factory's signature cannot take, before it is called (planquad.factories.params_refused)."""
    refused = params_refused(make, params, leading)
    if refused is not None:
        name, why = refused
        field = "controller.params" + (f".{name}" if name else "")
        raise ScenarioError(f"{scenario.where('controller', 'params', *(name,) * bool(name))}: {field}: "
                            f"{why.replace('of it', f'of {factory}', 1)}; fix the name or remove it")


def unknown_param(error: TypeError, params: dict, scenario: Scenario, factory: str) -> ScenarioError | None:
    """The ScenarioError for a TypeError "unexpected keyword argument 'NAME'" naming one of the
    params (a factory that passes **params on to a class), else None: the factory's own failure."""
    name = param_unexpected(error, params)
    if name is None:
        return None
    return ScenarioError(f"{scenario.where('controller', 'params', name)}: controller.params.{name}: not a "
                         f"parameter of {factory} ({printable(str(error), 160)}); fix the name or remove it")


def plant_for(scenario: Scenario, law=None, *, artefacts: bool = True) -> Plant:
    """The scenario's real plant, with an integrator per state of its law (artefacts: with the
    MJCF and MJB a log attaches)."""
    law = law_for(scenario) if law is None else law
    return build_plant(scenario.plant, scenario.actuator, timestep=scenario.timestep,
                       integrator=scenario.integrator, path=scenario.model_file or MODEL_PATH,
                       controller_states=law.state_names, artefacts=artefacts, ground=ground_of(scenario))


def ground_of(scenario: Scenario) -> float | None:
    """The height of the ground plane the scenario's model gets (ground effect, or
    `aerodynamics.ground: true`), or None: none, the model as every earlier release built it."""
    air = scenario.disturbances.air
    return air.params.ground_height if air is not None and air.ground else None


def _terminal_weight(scenario: Scenario) -> np.ndarray | None:
    """Qf: zero (Drake's default), Q, or the ARE's P at the horizon (gains that do not fade)."""
    if scenario.controller.Qf == "zero":
        return None
    if scenario.controller.Qf == "Q":
        return scenario.weights.Q_matrix
    x, u = reference_from_flat(scenario.trajectory.flat(np.array([scenario.duration]), 4), scenario.model)
    A, B = jacobians(x, u, scenario.model)
    return solve_care(A, B, scenario.weights.Q_matrix, scenario.weights.R_matrix)[0]


def initial_state(scenario: Scenario) -> np.ndarray:
    """x(0): on the reference unless the scenario gives six numbers. Shape (6,)."""
    if scenario.initial_state is not None:
        return np.array(scenario.initial_state, dtype=float)
    inversion = feedforward_inversion(scenario)
    if inversion is not None:       # on the drag-aware reference (its theta, thetadot)
        return inversion.reference(scenario.trajectory.flat(0.0, inversion.order))[0]
    return state_from_flat(scenario.trajectory.flat(0.0, 4), scenario.model)


@dataclasses.dataclass(frozen=True)
class NamedCode:
    """A factory a log's scenario names: the field, the path as written, its module, and the
    SHA-256 of the controller's source the log recorded (None: none recorded)."""

    field: str
    path: str
    module: str | None
    source_sha256: str | None


def code_named_by(log) -> list[NamedCode]:
    """What code a run log names (its scenario attachment's factories), read without importing
    anything: what `replay --verify` would import, given consent."""
    from planquad.factories import SHA256, is_factory_path, named_code
    from planquad.scenario.yaml_lines import read_yaml

    try:
        document = read_yaml(log.attachments.get("scenario.yaml", b"").decode("utf-8"))
    except (PlanquadError, UnicodeDecodeError, ValueError, RecursionError):
        return []                           # replay --verify says what is wrong with it
    identity = (log.summary or {}).get("controller") if isinstance(log.summary, dict) else None
    digest = identity.get("source_sha256") if isinstance(identity, dict) else None
    named = []
    for field, path in named_code(document):
        module = path.partition(":")[0] if is_factory_path(path) else None
        recorded = digest if field == "controller.factory" and isinstance(digest, str) and \
            SHA256.fullmatch(digest) else None
        named.append(NamedCode(field, path if isinstance(path, str) else repr(path), module, recorded))
    return named


def objects_recorded_by(log) -> list[str]:
    """Why a run log cannot be re-simulated from the file alone: its scenario records a Python
    object (planquad.scenario.objects.not_resimulable); [] when it can. Imports nothing."""
    from planquad.scenario.objects import not_resimulable
    from planquad.scenario.yaml_lines import read_yaml

    try:
        return not_resimulable(read_yaml(log.attachments.get("scenario.yaml", b"").decode("utf-8")))
    except (PlanquadError, UnicodeDecodeError, ValueError, RecursionError):
        return []                           # replay --verify says what is wrong with it
