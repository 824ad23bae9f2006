"""One closed-loop run of a scenario, end to end: check, build, simulate, log, summarise."""

from __future__ import annotations

import contextlib
import dataclasses
import pathlib
import os
import shutil
import sys
import time

import numpy as np

from planquad import numerics
from planquad.errors import ControllerError, InfeasibleReference, LogWriteFailed, OutputError, SimulationDiverged
from planquad.experiments.assemble import feedforward_inversion, initial_state, law_for, plant_for
from planquad.experiments.pipeline import BackgroundSink
from planquad.experiments.progress import Meter, Throughput, check_progress
from planquad.experiments.signals import stop_on_signals
from planquad.experiments.summary import RunSummary, steps_frame
from planquad.logs.provenance import vehicle_metadata
from planquad.logs.writer import ENCODINGS, RunLogWriter
from planquad.factories import NO_TRUST, Trust
from planquad.reference import feasibility
from planquad.scenario.loader import load_resolved
from planquad.scenario.model import Scenario
from planquad.scenario.objects import not_resimulable
from planquad.scenario.overrides import document, require_described
from planquad.sim.continuous import Outcome, simulate
from planquad.sim.metrics import TrackingStats
from planquad.sim.records import StepBlock, logged_states
from planquad.experiments.advice import command_watch, design_warnings, run_warnings
from planquad.sim.watch import ReversalCounter
from planquad.version import __version__

REFERENCE_PATH_POINTS = 2000     # samples of the reference drawn in the log's /scene


@dataclasses.dataclass(frozen=True)
class RunResult:
    """A run: the scenario flown, its log (None if none was written), how it ended, its
    summary (the log's /planquad/summary), and every step (None unless kept): a user's
    controller's signals in steps.signals (n, k) named by signal_names, its own states in
    steps.states (n, m) named by state_names. throughput: the simulated steps and the seconds
    the simulation (with its logging) took."""

    scenario: Scenario
    log_path: pathlib.Path | None
    outcome: Outcome
    summary: RunSummary
    steps: StepBlock | None = None
    signal_names: tuple[str, ...] = ()
    state_names: tuple[str, ...] = ()
    throughput: Throughput | None = None

    def to_frame(self):
        """Every step as a pandas DataFrame (planquad.experiments.summary.steps_frame)."""
        return steps_frame(self._kept(), self.signal_names, self.state_names)

    def signal(self, name: str) -> np.ndarray:
        """One of the controller's logged values over the steps. Shape (n,)."""
        from planquad.logs.reader import named_column

        return named_column(self._kept().signals, self.signal_names, name, "signal")

    def state(self, name: str) -> np.ndarray:
        """One of the controller's own states (its `states`) at each step's start. Shape (n,)."""
        from planquad.logs.reader import named_column

        return named_column(self._kept().states, self.state_names, name, "state")

    @property
    def steps_per_second(self) -> float | None:
        """Simulated physics steps per second of wall time (None if none were timed)."""
        return None if self.throughput is None else self.throughput.steps_per_second

    def _kept(self) -> StepBlock:
        if self.steps is None:
            raise ValueError("this run kept no steps (fly(..., keep_steps=True) keeps them)")
        return self.steps

    def raise_for_outcome(self) -> None:
        """Raise unless the run completed: ControllerError where the controller failed,
        SimulationDiverged otherwise (with an interrupting signal's exit code). One line: the
        reason and the partial log's path."""
        if self.outcome.status != "completed":
            where = (f"the log {self.log_path} holds the {self.outcome.steps} steps before it"
                     if self.log_path is not None else f"{self.outcome.steps} steps flew before it")
            kind = ControllerError if self.outcome.status == "failed" else SimulationDiverged
            error = kind(f"run {self.outcome.status}: {self.outcome.reason}; {where}")
            error.exit_code = self.outcome.exit_code
            raise error


MAX_CARRIED_BYTES = 10 << 20     # a file a scenario names (a CSV, an MJCF), carried in its log


def attachable(scenario: Scenario) -> tuple[str, dict[str, bytes]]:
    """The scenario text a log attaches and the files it carries, so that the log replays alone:
    each file the scenario names (a waypoint CSV, a model_file) travels as files/<its name>
    and the attached text names it so; a scenario naming no file is attached as given."""
    from planquad.scenario.overrides import document, to_text

    doc, files = document(scenario), {}
    here = scenario.path.parent if scenario.path is not None else pathlib.Path(".")
    for field, block, key in _naming(doc):
        source = here / block[key]
        name = pathlib.PurePath(block[key]).name
        if name in {pathlib.PurePath(n).name for n in files}:
            name = f"{field.replace('.', '_')}_{name}"          # two files of one name
        files[f"files/{name}"] = _carried(source, field)
        block[key] = name
    if not files:
        return scenario.text, {}
    from planquad.printable import printable      # one comment line, whatever the file's name holds

    return to_text(doc, header=f"# {printable(scenario.source, None)}, with the files it names carried in this "
                               f"log\n"), files


def named_files(scenario: Scenario) -> list[tuple[str, pathlib.Path]]:
    """(field, path) of each file the scenario names (a waypoint CSV, a model_file), as read."""
    from planquad.scenario.overrides import document

    here = scenario.path.parent if scenario.path is not None else pathlib.Path(".")
    return [(field, here / block[key]) for field, block, key in _naming(document(scenario))]


def _naming(doc: dict) -> list[tuple[str, dict, str]]:
    """(field, block, key) of each entry of a scenario document that names a file."""
    named = []
    trajectory = doc.get("trajectory")
    if isinstance(trajectory, dict) and trajectory.get("type") == "csv":
        named.append(("trajectory.file", trajectory, "file"))
    if isinstance(trajectory, dict) and trajectory.get("type") == "retimed" and \
            isinstance(trajectory.get("reference"), dict) and trajectory["reference"].get("type") == "csv":
        named.append(("trajectory.reference.file", trajectory["reference"], "file"))   # what check --retime writes
    if doc.get("model_file"):
        named.append(("model_file", doc, "model_file"))
    wind = doc.get("wind")
    if isinstance(wind, dict) and isinstance(wind.get("series"), dict) and wind["series"].get("file"):
        named.append(("wind.series.file", wind["series"], "file"))
    return named


def _carried(path: pathlib.Path, field: str) -> bytes:
    """A named file's bytes: a regular file of at most MAX_CARRIED_BYTES (never a FIFO or a device)."""
    import stat

    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_CARRIED_BYTES:
            raise OutputError(f"{field}: {path} is not a regular file of at most {MAX_CARRIED_BYTES} bytes")
        return path.read_bytes()
    except OSError as error:
        raise OutputError(f"{field}: cannot read {path} ({error.strerror})") from None


def _open_log_path(path: pathlib.Path, overwrite: bool) -> pathlib.Path:
    """The log's path, refused before any work: a symbolic link or anything but a regular file
    (a folder, a device, a FIFO: even with --force), an existing log without --force, a
    missing folder."""
    if path.is_symlink():
        raise OutputError(f"{path}: is a symbolic link; planquad writes a log only as a regular file "
                          f"of its own (pass another --log)")
    if path.exists() and not path.is_file():
        raise OutputError(f"{path}: exists and is not a regular file; pass another --log")
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: log exists; pass --force to overwrite it or --log PATH")
    if not path.parent.is_dir():
        raise OutputError(f"{path}: folder {path.parent} does not exist; create it or pass --log PATH")
    return path


LOG_BYTES_PER_STEP = 300      # measured: Case B's 20,000 steps take 5.9 MB (zstd, /tf at 100 Hz)


def _require_room(path: pathlib.Path, n_steps: int) -> None:
    """Refuse, before any work, a log the folder's free space cannot hold (--force tries anyway)."""
    need, free = n_steps * LOG_BYTES_PER_STEP, shutil.disk_usage(path.parent).free
    if need > free:
        raise OutputError(f"{path}: a log of {n_steps} steps takes about {need / 1e9:.3g} GB and "
                          f"{path.parent} has {free / 1e9:.3g} GB free; shorten the run, log elsewhere "
                          f"(--log), or pass --force to try anyway")


def _claim(path: pathlib.Path, overwrite: bool) -> None:
    """Make room for a new log at `path`: with --force an existing regular file is removed; the
    writer then creates the file exclusively (O_EXCL, O_NOFOLLOW), so two runs to one --log
    never share a file (the second is refused) and no link is written through."""
    if overwrite and path.is_file() and not path.is_symlink():
        path.unlink(missing_ok=True)


def check(scenario: Scenario, *, verdict_only: bool = False) -> feasibility.Report:
    """The pre-flight report of the scenario's reference (`planquad check`). verdict_only: what
    `run` needs, the first violation (the extremes may then be a coarse grid's: feasibility.check)."""
    return feasibility.check(scenario.trajectory, scenario.model, duration=scenario.duration,
                             timestep=scenario.timestep, actuator=scenario.actuator,
                             inversion=feedforward_inversion(scenario), verdict_only=verdict_only)


def run_scenario(scenario_path: pathlib.Path, *, log_path: pathlib.Path | None = None,
                 overwrite: bool = False, fly_unflyable: bool = False, trust: Trust = NO_TRUST,
                 progress=None, log_encoding: str = "protobuf") -> RunResult:
    """Simulate the scenario file and write its log; raise PlanquadError before any work if it can't.

    SIGINT/SIGTERM end the run between blocks with outcome "interrupted" and a
    finished log. `fly_unflyable` skips the pre-flight refusal (the run then stops
    where the reference becomes singular). trust: the modules the file may name
    (planquad.factories; none by default). progress: as fly's. log_encoding: as fly's.
    """
    started = time.perf_counter()
    return run_loaded(load_resolved(scenario_path, trust=trust), log_path=log_path, overwrite=overwrite,
                      fly_unflyable=fly_unflyable, started=started, progress=progress, log_encoding=log_encoding)


def run_loaded(scenario: Scenario, *, log_path: pathlib.Path | None = None, overwrite: bool = False,
               fly_unflyable: bool = False, started: float | None = None, progress=None,
               log_encoding: str = "protobuf") -> RunResult:
    """run_scenario for a scenario already loaded (and perhaps varied, as `compare` does): the
    log at log_path (default: the scenario's `log`), no steps kept in memory."""
    return fly(scenario, log=pathlib.Path(log_path or scenario.log), overwrite=overwrite,
               fly_unflyable=fly_unflyable, started=started, keep_steps=False, progress=progress,
               log_encoding=log_encoding)


def with_choices(scenario: Scenario, controller=None, trajectory=None) -> Scenario:
    """The scenario with the caller's controller (a preset name, a factory "module:name" or a
    Controller object: planquad.experiments.choice) and trajectory (a Trajectory object, or a
    `trajectory:` block as a file writes it) in place of its own; its text records them."""
    if trajectory is not None:
        scenario = scenario.with_overrides({"trajectory": trajectory})
    if controller is not None:
        from planquad.experiments.choice import with_controller

        scenario = with_controller(scenario, controller)
    return scenario


def fly(scenario: Scenario, controller=None, *, trajectory=None, log: pathlib.Path | None = None,
        overwrite: bool = False, fly_unflyable: bool = False, keep_steps: bool = True,
        started: float | None = None, progress=None, log_encoding: str = "protobuf") -> RunResult:
    """Simulate the scenario (with `controller` and `trajectory` instead of its own, if given:
    with_choices); write its log when `log` names a file; keep every step in RunResult.steps.

    Raises PlanquadError before any work if it can't (an unflyable reference unless
    fly_unflyable, an existing log unless overwrite). SIGINT/SIGTERM end the run between
    blocks with outcome "interrupted" and a finished log; a controller that raises or returns
    a non-finite command ends it as "failed" (the reason names the time and step), the log
    finished with its summary. progress: planquad.experiments.progress (None: a bar on a
    terminal; a callable gets (steps done, steps in all) after each block). log_encoding: the
    log's /planquad/step record, "protobuf" (planquad.Step) or "json" (as logs before 0.7.0).
    """
    started = time.perf_counter() if started is None else started
    check_progress(progress)
    if log_encoding not in ENCODINGS:
        raise OutputError(f"log encoding {log_encoding!r}: expected one of {', '.join(ENCODINGS)} "
                          f"(--log-encoding json writes the JSON step record of logs before 0.7.0)")
    require_described(scenario)
    scenario = with_choices(scenario, controller, trajectory)
    if log is not None and not overwrite and pathlib.Path(log).parent.is_dir():
        # The disk's room first: the pre-flight check takes minutes at the step limit.
        _require_room(pathlib.Path(log), scenario.n_steps)
    if not fly_unflyable:
        # Refuse an unflyable reference before anything is built, on the stage grid the law will see.
        report = check(scenario, verdict_only=True)
        if not report.flyable:
            raise InfeasibleReference(report.violation.message()
                                      + " (planquad check shows the margins; --force flies it anyway)")
    log_path = None if log is None else _open_log_path(pathlib.Path(log), overwrite)
    law = law_for(scenario)
    plant = plant_for(scenario, law)
    x0 = initial_state(scenario)
    stats, kept, watch = TrackingStats(), [], command_watch(scenario)
    meter = Meter(progress, scenario.n_steps, desc=scenario.name)
    if log_path is not None:
        _claim(log_path, overwrite)
    try:
        writer = contextlib.nullcontext(None) if log_path is None else _log_writer(log_path, scenario, plant, law, log_encoding)
        with writer as log_file:
            def sink(block):
                if log_file is not None:
                    log_file.write_block(block)
                stats.update(block)
                watch.update(block.thrust_cmd)
                meter.to(meter.done + len(block))
                if keep_steps:
                    kept.append(block)

            refused = None
            with stop_on_signals() as stop, meter:
                _compile_first(law)
                flying = time.perf_counter()
                try:
                    outcome = simulate_with(plant, law, sink, sampling=scenario.controller.sampling,
                                            warning_field=scenario.warning_field,
                                            n_steps=scenario.n_steps, x0=x0,
                                            max_position_error=scenario.abort_position_error, stop=stop,
                                            disturbances=scenario.disturbances)
                except ControllerError as error:
                    # At its first call (its initial command or states), before any step: the log
                    # says why, and the call raises (a failure later is the outcome "failed").
                    refused, outcome = error, Outcome("failed", 0, str(error), "python")
                throughput = Throughput(outcome.steps, time.perf_counter() - flying)
                meter.close(finished=outcome.status == "completed")
                if outcome.status == "interrupted":
                    outcome = dataclasses.replace(outcome, reason=f"interrupted by {stop.name}",
                                                  exit_code=stop.exit_code)
            summary = _summary(scenario, law, outcome, stats, time.perf_counter() - started, watch)
            if log_file is not None:
                log_file.write_summary(summary)
        if refused is not None:         # one line still, naming the log that says why
            if log_path is not None:
                raise ControllerError(f"{refused}; the log {log_path} holds its summary (no steps flew)") from None
            raise refused
    except FileExistsError:
        raise OutputError(f"{log_path}: another run is writing this log (or wrote it meanwhile); pass "
                          f"--log PATH, or --force once it is done") from None
    except OSError as error:
        if log_path is None:
            raise
        raise LogWriteFailed(_give_up_on_log(log_path, error, stats.steps)) from None
    steps = StepBlock.concat(kept) if kept else None
    return RunResult(scenario, log_path, outcome, RunSummary.from_dict(summary), steps, law.signal_names,
                     logged_states(law), throughput)


def _log_writer(path: pathlib.Path, scenario: Scenario, plant, law, encoding: str) -> RunLogWriter:
    text, files = attachable(scenario)
    return log_writer(path, scenario, plant, law, text=text, files=files, environment=numerics.environment(),
                      exclusive=True, encoding=encoding)


def log_writer(path: pathlib.Path, scenario: Scenario, plant, law, *, text: str, files: dict[str, bytes],
               environment: dict[str, str], exclusive: bool, states: bool = True,
               encoding: str = "protobuf") -> RunLogWriter:
    """The writer of the log of `scenario` flown on `plant` by `law`: `text` and `files` the
    scenario as attached, `environment` what its bits depend on (planquad.numerics.environment)
    (replay's verify writes the log a run would have written, to compare it with the one given;
    states=False: without the controller's states, as releases before 0.5.0 wrote it; encoding:
    the step record's, planquad.logs.writer.ENCODINGS)."""
    t_path = np.linspace(0.0, scenario.duration, REFERENCE_PATH_POINTS)
    with np.errstate(all="ignore"):
        path_xz = np.nan_to_num(scenario.trajectory.flat(t_path, 0)[..., 0])
    metadata = {"planquad": __version__, **environment, "scenario": scenario.name,
                # The nominal model as resolved (MJCF defaults filled in), for replay.
                **vehicle_metadata(scenario.model)}
    return RunLogWriter(path, exclusive=exclusive, scenario_name=scenario.name, scenario_text=text,
                        model_xml=plant.xml, model_mjb=plant.mjb, reference_path=path_xz,
                        arm=scenario.plant.arm, metadata=metadata, attachments=files,
                        signal_names=law.signal_names, state_names=logged_states(law) if states else (),
                        aero=scenario.disturbances.air is not None,
                        motor_names=() if plant.motor is None else plant.motor.log_names(), encoding=encoding)


def _engine(sampling: str, warning_field: int):
    """planquad.sim.sampled.engine_for(sampling, warning_field=...): the continuous engine
    (simulate) for any sampling but "step", without importing the sampled engine's module,
    which a continuous run never uses (issue 25, item 3: start-up)."""
    if sampling != "step":
        return simulate
    from planquad.sim.sampled import engine_for

    return engine_for(sampling, warning_field=warning_field)


def simulate_with(plant, law, sink, *, sampling: str = "continuous", warning_field: int = 1,
                  **options) -> Outcome:
    """simulate() (or, sampling "step", simulate_sampled()) with every block handed to `sink`
    on a worker thread (overlapping the stepping); warning_field: a Scenario's (engine_for)."""
    engine = _engine(sampling, warning_field)
    with BackgroundSink(sink) as background, _quick_thread_switches():
        return engine(plant, law, sink=background, **options)


def simulate_logged(plant, law, log: RunLogWriter, stats: TrackingStats, *,
                    sampling: str = "continuous", **options) -> Outcome:
    """simulate_with() into a log and the tracking metrics."""
    def sink(block):
        log.write_block(block)
        stats.update(block)

    return simulate_with(plant, law, sink, sampling=sampling, **options)


def _give_up_on_log(path: pathlib.Path, error: OSError, steps: int) -> str:
    """Move a log that could not be finished out of the way, so no one takes it as complete
    (never over anything but a regular file)."""
    incomplete = path.with_name(path.name + ".incomplete")
    try:
        if incomplete.is_symlink() or (incomplete.exists() and not incomplete.is_file()):
            raise OSError("not a regular file")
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


def lyapunov_margin(scenario: Scenario, until: float, law=None) -> dict | None:
    """Min over [0, until] of κ⁺(t), eq. (40) corrected, for the frozen-time design (else None).

    Evaluated at the gain knots (every gain_spacing), where the law uses the ARE itself:
    those a run's law has already evaluated (`law`, the values its log holds), else
    computed here in blocks so that memory does not grow with the run.
    """
    if (scenario.controller.type != "tracking" or scenario.feedback != "lqr"
            or scenario.controller.gain != "frozen" or scenario.controller.integral is not None):
        return None
    seen = law.gains.kappa_min(until) if law is not None and hasattr(law.gains, "kappa_min") else None
    if seen is not None:
        return {"kappa_plus_min": seen[0], "at": seen[1]}
    from planquad.controllers.margin import kappa_along

    knots = np.arange(int(until / scenario.gain_spacing + 1e-9) + 1) * scenario.gain_spacing
    best = None
    for start in range(0, len(knots), 4000):
        t = knots[start:start + 4000]
        kappa = kappa_along(scenario.trajectory, scenario.model, scenario.weights, t)
        i = int(np.argmin(kappa))
        if best is None or kappa[i] < best["kappa_plus_min"]:
            best = {"kappa_plus_min": float(kappa[i]), "at": float(t[i])}
    return best


def _mpc_summary(law, steps: int | None) -> tuple[dict | None, list[str]]:
    """planquad.controllers.mpc_options.mpc_summary: (None, []) without loading that module where
    it is not loaded (no MpcOptions exists then, so no law is an MPC's: issue 25, item 3)."""
    mpc_options = sys.modules.get("planquad.controllers.mpc_options")
    return (None, []) if mpc_options is None else mpc_options.mpc_summary(law, steps)


def _summary(scenario: Scenario, law, outcome: Outcome, stats: TrackingStats, wall: float,
             watch: ReversalCounter | None = None) -> dict:
    simulated = outcome.steps * scenario.timestep
    error = stats.summary()
    controller = dataclasses.asdict(scenario.controller)
    if controller.get("drag", 0) is None:     # only a drag-aware feedforward has it (0.6.0): older logs lack it
        del controller["drag"]
    if controller.get("mpc") is None:
        controller.pop("mpc", None)         # a log of another law reads as before the MPC
    else:                                   # not scenario fields, or (solver, 0.8.0) the mpc section says it
        controller["mpc"] = {k: v for k, v in controller["mpc"].items()
                             if k not in ("terminal", "formulation", "solver")}
    if scenario.controller.type in ("python", "object"):    # who it was: class, parameters, source hash
        controller = {**getattr(law, "identity", {}), "sampling": scenario.controller.sampling}
    honest = not_resimulable(document(scenario))
    # Only where it cannot (a Python object flew): a log that re-simulates is as it was.
    record = {"resimulable": False, "not_resimulable": "; ".join(honest)} if honest else {}
    mpc, mpc_warnings = _mpc_summary(law, outcome.steps)
    if mpc is not None:
        record["mpc"] = mpc
    return {"scenario": scenario.name, "outcome": outcome.status, "reason": outcome.reason,
            "steps": outcome.steps, "simulated_time": simulated, "timestep": scenario.timestep,
            "integrator": scenario.integrator,
            "feedback": scenario.feedback if scenario.controller.type == "tracking" else "python",
            "law": outcome.law, "controller": controller,
            "error": error, "lyapunov_margin": lyapunov_margin(scenario, simulated, law), "wall_time": wall,
            "real_time_factor": simulated / wall if wall > 0 else None,
            "warnings": design_warnings(scenario) + run_warnings(scenario, watch, error) + mpc_warnings,
            **record}


def _compile_first(law) -> None:
    """Compile a compiled controller's kernel (numba, once per process) before the clock
    starts, so that steps/s measures the flight. A kernel that cannot be compiled here is
    left to the engine, which says why in its own words."""
    if hasattr(law, "address"):
        from planquad.errors import NativeUnavailable, PlanquadError

        try:
            law.address()
        except (NativeUnavailable, PlanquadError):
            pass

