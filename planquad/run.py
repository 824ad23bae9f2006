"""One closed-loop run of a scenario, end to end: check, build, simulate, log, summarise."""

from __future__ import annotations

import contextlib
import dataclasses
import pathlib
import os
import platform
import sys
import time

import mujoco
import numpy as np

import planquad
from planquad.controller import ConstantGain, TrackingLaw
from planquad.dynamics import jacobians
from planquad.errors import InfeasibleReference, OutputError, PlanquadError
from planquad import preflight
from planquad.inversion import reference_from_flat, state_from_flat
from planquad.lqr import GainSchedule, lqr_gains, solve_care
from planquad.metrics import TrackingStats
from planquad.pipeline import BackgroundSink
from planquad.plant import MODEL_PATH, build_plant, default_vehicle
from planquad.recording import RunLogWriter
from planquad.scenario import Scenario, load_scenario
from planquad.sampled import engine_for
from planquad.signals import stop_on_signals
from planquad.sim import Outcome

REFERENCE_PATH_POINTS = 2000     # samples of the reference drawn in the log's /scene


class LogWriteFailed(PlanquadError):
    """The log could not be written to the end (disk full, file size limit, I/O error)."""

    exit_code = 1


@dataclasses.dataclass(frozen=True)
class RunResult:
    scenario: Scenario
    log_path: pathlib.Path
    outcome: Outcome
    summary: dict


def load_resolved(path: pathlib.Path) -> Scenario:
    """The scenario with its model's defaults: the shipped MJCF's, or its own `model_file`'s."""
    scenario = load_scenario(path, defaults=default_vehicle())
    if scenario.model_file is not None:
        scenario = load_scenario(path, defaults=default_vehicle(scenario.model_file))
    return scenario


def plant_for(scenario: Scenario, *, artefacts: bool = True):
    """The scenario's real plant, with the error integrators when the law has integral action
    (artefacts: with the MJCF and MJB a log attaches)."""
    return build_plant(scenario.plant, scenario.actuator, timestep=scenario.timestep,
                       integrator=scenario.integrator, path=scenario.model_file or MODEL_PATH,
                       integral=integral_action(scenario), adaptation=adaptive(scenario),
                       artefacts=artefacts)


def integral_action(scenario: Scenario) -> bool:
    return (scenario.feedback == "lqr" and scenario.controller.integral is not None
            and scenario.controller.gain == "frozen")


def adaptive(scenario: Scenario) -> bool:
    return scenario.feedback == "lqr" and scenario.controller.adaptation is not None


def law_for(scenario: Scenario) -> TrackingLaw:
    """The scenario's controller: the paper's law by default, or one of its options."""
    options = scenario.controller
    gains = None
    if scenario.feedback == "lqr":
        if options.gain == "frozen":
            gains = GainSchedule(scenario.trajectory, scenario.model, scenario.weights,
                                 spacing=scenario.gain_spacing, integral=options.integral)
        elif options.gain == "hover":
            hover = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            A, B = jacobians(hover[None], np.array([[scenario.model.mass * scenario.model.gravity, 0.0]]),
                             scenario.model)
            gains = ConstantGain(lqr_gains(A, B, scenario.weights)[0])
        else:
            from planquad.finite_horizon import FiniteHorizonGains
            gains = FiniteHorizonGains(scenario.trajectory, scenario.model, scenario.weights, t0=0.0,
                                       tf=scenario.duration, Qf=_terminal_weight(scenario))
    return TrackingLaw(scenario.trajectory, scenario.model, gains, feedforward=options.feedforward,
                       lag=options.lag_compensation,
                       adaptation=options.adaptation if adaptive(scenario) else None,
                       r=scenario.weights.R)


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
    return state_from_flat(scenario.trajectory.flat(0.0, 4), scenario.model)


def referenced_files(scenario: Scenario) -> dict[str, bytes]:
    """Files the scenario names (a waypoint CSV), by the name it gives: a log must replay alone."""
    import yaml

    block = (yaml.safe_load(scenario.text) or {}).get("trajectory")
    if isinstance(block, dict) and block.get("type") == "csv" and scenario.path is not None:
        return {f"files/{block['file']}": (scenario.path.parent / block["file"]).read_bytes()}
    return {}


def _open_log_path(path: pathlib.Path, overwrite: bool) -> pathlib.Path:
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: log exists; pass --force to overwrite it or --log PATH")
    if not path.parent.is_dir():
        raise OutputError(f"{path}: folder {path.parent} does not exist; create it or pass --log PATH")
    return path


def run_scenario(scenario_path: pathlib.Path, *, log_path: pathlib.Path | None = None,
                 overwrite: bool = False, fly_unflyable: bool = False) -> RunResult:
    """Simulate the scenario file and write its log; raise PlanquadError before any work if it can't.

    SIGINT/SIGTERM end the run between blocks with outcome "interrupted" and a
    finished log. `fly_unflyable` skips the pre-flight refusal (the run then stops
    where the reference becomes singular).
    """
    started = time.perf_counter()
    return run_loaded(load_resolved(scenario_path), log_path=log_path, overwrite=overwrite,
                      fly_unflyable=fly_unflyable, started=started)


def run_loaded(scenario: Scenario, *, log_path: pathlib.Path | None = None, overwrite: bool = False,
               fly_unflyable: bool = False, started: float | None = None) -> RunResult:
    """run_scenario for a scenario already loaded (and perhaps varied, as `compare` does)."""
    started = time.perf_counter() if started is None else started
    if not fly_unflyable:
        # Refuse an unflyable reference before anything is built, on the stage grid the law will see.
        report = preflight.check(scenario)
        if not report.flyable:
            raise InfeasibleReference(report.violation.message()
                                      + " (planquad check shows the margins; --force flies it anyway)")
    log_path = _open_log_path(pathlib.Path(log_path or scenario.log), overwrite)
    plant = plant_for(scenario)
    law = law_for(scenario)
    x0 = initial_state(scenario)
    stats = TrackingStats()
    t_path = np.linspace(0.0, scenario.duration, REFERENCE_PATH_POINTS)
    with np.errstate(all="ignore"):
        path_xz = np.nan_to_num(scenario.trajectory.flat(t_path, 0)[..., 0])
    metadata = {"planquad": planquad.__version__, "mujoco": mujoco.__version__,
                "numpy": np.__version__, "python": platform.python_version(),
                "scenario": scenario.name,
                # The nominal model as resolved (MJCF defaults filled in), for replay.
                **{f"model.{f.name}": repr(getattr(scenario.model, f.name))
                   for f in dataclasses.fields(scenario.model)}}
    try:
        with RunLogWriter(log_path, scenario_name=scenario.name, scenario_text=scenario.text,
                          model_xml=plant.xml, model_mjb=plant.mjb, reference_path=path_xz,
                          arm=scenario.plant.arm, metadata=metadata,
                          attachments=referenced_files(scenario)) as log:
            with stop_on_signals() as stop:
                outcome = simulate_logged(plant, law, log, stats, sampling=scenario.controller.sampling,
                                          n_steps=scenario.n_steps, x0=x0,
                                          max_position_error=scenario.abort_position_error, stop=stop,
                                          disturbances=scenario.disturbances)
                if outcome.status == "interrupted":
                    outcome = dataclasses.replace(outcome, reason=f"interrupted by {stop.name}",
                                                  exit_code=stop.exit_code)
            summary = _summary(scenario, outcome, stats, time.perf_counter() - started)
            log.write_summary(summary)
    except OSError as error:
        raise LogWriteFailed(_give_up_on_log(log_path, error, stats.steps)) from None
    return RunResult(scenario, log_path, outcome, summary)


def simulate_logged(plant, law: TrackingLaw, log: RunLogWriter, stats: TrackingStats, *,
                    sampling: str = "continuous", **options) -> Outcome:
    """simulate() (or, sampling "step", simulate_sampled()) with every block logged and measured
    on a worker thread (overlapping the stepping)."""
    def sink(block):
        log.write_block(block)
        stats.update(block)

    engine = engine_for(sampling)
    with BackgroundSink(sink) as background, _quick_thread_switches():
        return engine(plant, law, sink=background, **options)


def _give_up_on_log(path: pathlib.Path, error: OSError, steps: int) -> str:
    """Move a log that could not be finished out of the way, so no one takes it as complete."""
    incomplete = path.with_name(path.name + ".incomplete")
    try:
        os.replace(path, incomplete)
        where = f"the {steps} steps written before it are in {incomplete} (planquad replay reads it)"
    except OSError:
        where = f"{path} is incomplete"
    return f"{path}: cannot write the log ({error.strerror or error}); {where}"


@contextlib.contextmanager
def _quick_thread_switches(seconds: float = 2e-4):
    """Let the simulation thread take the GIL back soon after each native block.

    Python's default 5 ms switch interval would leave it waiting on the logging
    thread at every block boundary.
    """
    previous = sys.getswitchinterval()
    sys.setswitchinterval(seconds)
    try:
        yield
    finally:
        sys.setswitchinterval(previous)


def lyapunov_margin(scenario: Scenario, until: float) -> dict | None:
    """Min over [0, until] of κ⁺(t), eq. (40) corrected, for the frozen-time design (else None).

    Evaluated at the gain knots (every gain_spacing), where the law uses the ARE itself,
    in blocks so that memory does not grow with the run.
    """
    if (scenario.feedback != "lqr" or scenario.controller.gain != "frozen"
            or scenario.controller.integral is not None):
        return None
    from planquad.margin import kappa_along

    knots = np.arange(int(until / scenario.gain_spacing + 1e-9) + 1) * scenario.gain_spacing
    best = None
    for start in range(0, len(knots), 4000):
        t = knots[start:start + 4000]
        kappa = kappa_along(scenario.trajectory, scenario.model, scenario.weights, t)
        i = int(np.argmin(kappa))
        if best is None or kappa[i] < best["kappa_plus_min"]:
            best = {"kappa_plus_min": float(kappa[i]), "at": float(t[i])}
    return best


def _summary(scenario: Scenario, outcome: Outcome, stats: TrackingStats, wall: float) -> dict:
    simulated = outcome.steps * scenario.timestep
    return {"scenario": scenario.name, "outcome": outcome.status, "reason": outcome.reason,
            "steps": outcome.steps, "simulated_time": simulated, "timestep": scenario.timestep,
            "integrator": scenario.integrator, "feedback": scenario.feedback, "law": outcome.law,
            "controller": dataclasses.asdict(scenario.controller),
            "error": stats.summary(), "lyapunov_margin": lyapunov_margin(scenario, simulated), "wall_time": wall,
            "real_time_factor": simulated / wall if wall > 0 else None}


def format_summary(result: RunResult) -> str:
    """The terminal table: max |e|, RMS and final error of X, Z, theta; wall time; real-time factor."""
    s = result.summary
    lines = [f"planquad run: {s['scenario']}  ({s['outcome']}: {s['simulated_time']:.3f} s simulated, "
             f"{s['steps']} steps, {s['integrator']} at {s['timestep'] * 1e3:g} ms, "
             f"feedback {s['feedback']})",
             f"  {'':12}{'max |e|':>12}{'RMS e':>12}{'final e':>12}"]
    for name in ("X", "Z", "theta"):
        e = s["error"][name]
        lines.append(f"  {name + ' [' + e['unit'] + ']':12}{e['max_abs']:12.4g}{e['rms']:12.4g}"
                     f"{e['final']:12.4g}")
    rtf = s["real_time_factor"]
    lines.append(f"  max position error {s['error']['max_position_error']:.4g} m; "
                 f"steps with a saturated rotor: {s['error']['saturated_steps']}")
    lines.append(f"  wall time {s['wall_time']:.2f} s, real-time factor "
                 f"{rtf:.1f}x" if rtf else f"  wall time {s['wall_time']:.2f} s")
    margin = s.get("lyapunov_margin")
    if margin:
        lines.append(f"  Lyapunov margin (eq. 40): min kappa+ {margin['kappa_plus_min']:.4g} at "
                     f"t = {margin['at']:.2f} s")
    lines.append(f"  log: {result.log_path}")
    return "\n".join(lines)
