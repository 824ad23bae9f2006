"""planquad's public API: the functions `import planquad` exports (planquad/__init__.py).

Every function here is a short front to one experiment, so that a researcher can
go from a scenario to arrays, figures, comparisons, sweeps and replays in Python
with the same objects the `planquad` command uses. docs/api.md shows each one.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING

from planquad.errors import ScenarioError
from planquad.scenario.model import Scenario

if TYPE_CHECKING:   # the return types, imported lazily at run time (each command imports what it uses)
    from planquad.experiments.run import RunResult
    from planquad.experiments.sweep import SweepResult
    from planquad.logs.reader import RunLog
    from planquad.experiments.retiming import RetimeReport
    from planquad.reference.feasibility import Report as FlightReport
    from planquad.viz.video import RenderResult


Trusted = str | Iterable[str]     # module names a call consents to import (docs/api.md, "Trust")


def _trust(trust_code: bool, trust: Trusted, allow_files=()):
    from planquad.factories import Trust

    return Trust.given(trust_code, trust, allow_files)


def load_scenario(path: str | os.PathLike, *, trust_code: bool = False, trust: Trusted = (),
                  allow_files: Iterable[str | os.PathLike] = ()) -> Scenario:
    """Read and validate a scenario file; omitted model fields take the MJCF's defaults (or
    its own `model_file`'s). Raises ScenarioError (one line: file, line, field, fix). A file
    that names a module (a factory) is refused unless you consent: trust=("my_pkg",) for those
    modules, trust_code=True for any (docs/api.md, "Trust"). The files it names (a CSV, a
    model_file) must lie in its folder or below, or in a folder of allow_files."""
    from planquad.scenario.loader import load_resolved

    return load_resolved(path, trust=_trust(trust_code, trust, allow_files))


def parse_scenario(text: str, base_dir: str | os.PathLike = ".", *, source: str = "<scenario>",
                   trust_code: bool = False, trust: Trusted = (),
                   allow_files: Iterable[str | os.PathLike] = ()) -> Scenario:
    """A scenario from YAML text; files it names (a CSV, a model_file) are relative to base_dir,
    in it or below (or in a folder of allow_files); trust_code, trust: as load_scenario's."""
    from planquad.scenario.loader import parse_scenario as parse
    from planquad.sim.plant import default_vehicle

    path = pathlib.Path(base_dir) / "scenario.yaml"
    consent = _trust(trust_code, trust, allow_files)
    scenario = parse(text, source=source, defaults=default_vehicle(), path=path, trust=consent)
    if scenario.model_file is not None:
        scenario = parse(text, source=source, defaults=default_vehicle(scenario.model_file), path=path,
                         trust=consent)
    return scenario


def _scenario(scenario_or_path, trust_code: bool = False, trust: Trusted = ()) -> Scenario:
    """A Scenario as given (it keeps the consent it was read with), or the file read with this one."""
    if isinstance(scenario_or_path, Scenario):
        return scenario_or_path
    return load_scenario(scenario_or_path, trust_code=trust_code, trust=trust)


def check(scenario, *, trust_code: bool = False, trust: Trusted = ()) -> "FlightReport":
    """Is the reference flyable with the scenario's nominal model and rotor limits, and by what
    margin, before simulating (`planquad check`). Returns a FlightReport: .flyable,
    .violation (the first, with its time and value), .extremes. trust_code, trust: for a path,
    as load_scenario's."""
    from planquad.experiments.run import check as check_scenario

    return check_scenario(_scenario(scenario, trust_code, trust))


def retime(scenario, margin: float = 0.1, *, uniform: bool = False, trust_code: bool = False,
           trust: Trusted = ()) -> "RetimeReport":
    """Slow the reference down until its nominal feedforward keeps each rotor thrust `margin` (a
    fraction of thrust_max - thrust_min; without thrust_max, of the hover thrust m g / 2) inside
    the plant's limits (`planquad check --retime`): the smallest uniform slow-down, and (unless
    uniform) a speed along the path shaped by SLSQP, both verified on the check's grid. Returns
    a RetimeReport: .uniform and .varying (each .ratio, .duration, .before and .after margins),
    .scenario (the re-timed Scenario, `type: retimed`), .write(path). InfeasibleReference where
    no re-timing can. trust_code, trust: for a path, as load_scenario's."""
    from planquad.experiments.retiming import retime as retime_scenario

    return retime_scenario(_scenario(scenario, trust_code, trust), margin=margin, uniform=uniform)


def fly(scenario, controller=None, *, trajectory=None, log: str | os.PathLike | None = None,
        force: bool = False, fly_unflyable: bool = False, keep_steps: bool = True, progress=None,
        trust_code: bool = False, trust: Trusted = (), log_encoding: str = "protobuf") -> "RunResult":
    """Simulate a scenario (a Scenario or a path), with its own controller or `controller`: an
    object of the Controller protocol, a factory "package.module:name" (yours: named here, it
    needs no other consent) or a preset name ("paper", "integral", ...); and with its own
    trajectory or `trajectory` (an object of the Trajectory protocol, or a block as a file
    writes it). Returns a RunResult: .steps (every logged field as arrays; a controller's own
    .signals and .states), .summary (a RunSummary), .outcome, .steps_per_second, .to_frame(),
    .signal(name), .state(name). `log`: an MCAP file to write (None: none); force: overwrite
    it. An unflyable reference is refused unless fly_unflyable. progress: None (a bar on
    stderr when it is a terminal), True, False, or a callable progress(done, total) in steps.
    trust_code, trust: for a path, as load_scenario's. log_encoding: the log's step record,
    "protobuf" (planquad.Step, the default) or "json" (as logs before 0.7.0; docs/log-format.md)."""
    from planquad.experiments.run import fly as fly_scenario

    return fly_scenario(_scenario(scenario, trust_code, trust), controller, trajectory=trajectory,
                        log=None if log is None else pathlib.Path(log),
                        overwrite=force, fly_unflyable=fly_unflyable, keep_steps=keep_steps, progress=progress,
                        log_encoding=log_encoding)


@dataclasses.dataclass(frozen=True)
class Comparison:
    """Several controllers on one scenario: their runs by name, in order."""

    results: dict

    @property
    def steps_per_second(self) -> float | None:
        """Simulated steps of all the runs per second of their simulation time."""
        from planquad.experiments.progress import Throughput

        timed = [r.throughput for r in self.results.values() if r.throughput is not None]
        return Throughput(sum(t.steps for t in timed), sum(t.seconds for t in timed)).steps_per_second

    def table(self) -> str:
        """The table `planquad compare` prints."""
        from planquad.cli.text import format_table

        return format_table(list(self.results.items()))

    def to_frame(self):
        """One row per controller: RMS and max errors, peak thrust, saturation, κ⁺, outcome."""
        import pandas

        rows = []
        for name, result in self.results.items():
            s = result.summary
            margin = s.lyapunov_margin
            rows.append({"controller": name, "rms_X": s.error.X.rms, "rms_Z": s.error.Z.rms,
                         "max_X": s.error.X.max_abs, "max_Z": s.error.Z.max_abs,
                         "max_position_error": s.error.max_position_error,
                         "rms_position_error": s.error.rms_position_error,
                         "peak_thrust": s.error.peak_thrust, "saturated_steps": s.error.saturated_steps,
                         "kappa_plus_min": None if margin is None else margin.kappa_plus_min,
                         "outcome": s.outcome})
        return pandas.DataFrame(rows).set_index("controller")


def compare(scenario, controllers: Mapping[str, object] | Sequence[str], *,
            out_dir: str | os.PathLike | None = None, force: bool = False, progress=None,
            trust_code: bool = False, trust: Trusted = ()) -> Comparison:
    """Fly the scenario with each controller: {name: a preset name ("paper", "integral", ...), a
    factory "package.module:name" (yours: named here, it needs no other consent), or a
    Controller object}; a list of preset or factory names names them by themselves. out_dir:
    write each run's log there (<scenario>-<name>.mcap). progress: as fly's (a callable hears
    the steps of all the runs, in all). trust_code, trust: for a path, as load_scenario's."""
    from planquad.experiments.choice import variant, with_controller
    from planquad.experiments.run import fly as fly_scenario

    base = _scenario(scenario, trust_code, trust)
    if not isinstance(controllers, Mapping):
        controllers = {name: name for name in controllers}
    for name in controllers:     # each names a log in out_dir: a plain file name, nothing outside it
        if not (isinstance(name, str) and name and "/" not in name and "\\" not in name and "\0" not in name
                and name not in (".", "..") and len(name) <= 128):
            raise ScenarioError(f"compare: a controller's name {name!r:.80} names its log "
                                f"(<scenario>-<name>.mcap): expected a plain name, no slashes, at most 128 characters")
    folder = None if out_dir is None else pathlib.Path(out_dir)
    if folder is not None:
        from planquad.files import made_folder

        made_folder(folder)
    flown = []
    for name, choice in controllers.items():     # every variant built (and refused) before flying
        if isinstance(choice, str):
            flown.append((name, variant(base, choice, name=name)))
        else:
            flown.append((name, with_controller(base, choice, name=f"{base.name}-{name}")))
    from planquad.experiments.progress import check_progress

    check_progress(progress)
    total, before, results = sum(s.n_steps for _, s in flown), 0, {}
    for name, scenario_flown in flown:
        log = None if folder is None else folder / f"{base.name}-{name}.mcap"
        told = progress
        if callable(progress) and not isinstance(progress, bool):     # one count over all the runs
            told = lambda done, _, base_steps=before: progress(base_steps + done, total)   # noqa: E731
        results[name] = fly_scenario(scenario_flown, log=log, overwrite=force, fly_unflyable=True,
                                     progress=told)
        before += scenario_flown.n_steps
    return Comparison(results)


def sweep(scenario, spec=None, controller=None, client=None, *, samples: int | None = None,
          seed: int | None = None, nthread: int = 2, progress=None, trust_code: bool = False,
          trust: Trusted = (), engine: str = "batch") -> "SweepResult":
    """Fly the scenario on every sample of a sweep: `spec` a SweepSpec, or a mapping as the
    scenario's `sweep:` block writes it ({"samples": 100, "vary": {"plant.mass": {"uniform":
    [0.3, 1.2]}}} or {"grid": {...}}); None: the scenario's own block. Any numeric field can
    vary ("trajectory.period", "controller.Q[2]", "initial_state[0]", "controller.params.kp").
    `controller`: a Controller object flown on every sample (vectorised over them), a factory
    "package.module:name" or a preset name, as fly's; client: a Dask client (the scenario and
    its objects travel to the workers by pickle: a class they cannot import is refused, naming
    it). progress: None (a bar of samples on stderr when it is a terminal), True, False, or a
    callable progress(done, total) in steps. Returns a SweepResult: .columns (arrays),
    .summary(), .to_frame(), .steps_per_second. trust_code, trust: for a path, as
    load_scenario's. engine: "batch" (mujoco.batch, rows bit for bit) or "mjx" (MuJoCo MJX on
    JAX's first device, pip install 'planquad[mjx]': the built-in law only, no client, rows
    within docs/sweeps.md's tolerance of batch's)."""
    from planquad.experiments.sweep import run_sweep
    from planquad.scenario.loader import sweep_spec_from

    base = _scenario(scenario, trust_code, trust)
    if controller is not None:       # the samples carry it: each is the scenario flown by it
        from planquad.experiments.choice import with_controller

        base = with_controller(base, controller)
    if spec is None:
        if base.sweep is None:
            raise ScenarioError(f"{base.source}: no `sweep:` block; pass spec=")
        spec = base.sweep
    elif isinstance(spec, Mapping):
        spec = sweep_spec_from(spec, source="spec")
    overrides = {k: v for k, v in (("samples", samples), ("seed", seed)) if v is not None}
    if overrides:
        spec = dataclasses.replace(spec, **overrides)
    if engine == "mjx":
        from planquad.experiments.sweep_mjx import run_sweep_mjx

        if client is not None:
            raise ScenarioError("engine='mjx' runs on JAX's device, not on a Dask client; pass client=None")
        return run_sweep_mjx(base, spec, progress=progress)
    if engine != "batch":
        raise ScenarioError(f"engine: expected 'batch' or 'mjx', got {engine!r}")
    return run_sweep(base, spec, client=client, nthread=nthread, progress=progress)


def read_log(path: str | os.PathLike) -> "RunLog":
    """A run log read back: .steps (every logged field as arrays), .summary, .attachments,
    .metadata, .signal_names; one-line LogError for a file that isn't a readable log."""
    from planquad.logs.reader import open_log

    return open_log(path)


@dataclasses.dataclass(frozen=True)
class ReplayReport:
    """What replay found: the log, and (with verify) whether it reproduced bit for bit."""

    log: object
    verified: bool | None
    message: str


def replay(path: str | os.PathLike, verify: bool = True, *, tolerance: float | None = None,
           progress=None, trust_code: bool = False, trust: Trusted = ()) -> ReplayReport:
    """Read a log and, with verify, re-simulate it from its own attachments and compare every
    logged step bit for bit (`planquad replay --verify`). A difference is verified=False with
    the first differing step and field in the message. A log written under another MuJoCo,
    numpy or CPU kernels that does not reproduce raises NotProvableHere, unless `tolerance`
    (absolute, SI units) judges it by its largest deviation per field. A log whose scenario
    names a module is re-simulated only with consent (trust_code, trust: as load_scenario's;
    UntrustedCode, exit 2, otherwise), and only from the source the log records (LogError
    otherwise). Without verify nothing is imported; the message names the code the log names.
    progress: of the re-simulation, as fly's."""
    from planquad.errors import VerifyFailed
    from planquad.experiments.assemble import code_named_by
    from planquad.experiments.replay import verify as verify_log
    from planquad.logs.reader import open_log

    consent = _trust(trust_code, trust)
    log = open_log(path)
    if not verify:
        from planquad.experiments.assemble import objects_recorded_by

        named = "".join(f"; names code: {c.field} {c.path!r}" for c in code_named_by(log))
        honest = "".join(f"; not re-simulable from the file: {reason}" for reason in objects_recorded_by(log))
        return ReplayReport(log, None, f"{path}: {len(log.steps)} steps{named}{honest}")
    try:
        return ReplayReport(log, True, verify_log(pathlib.Path(path), log, tolerance=tolerance,
                                                  trust=consent, progress=progress))
    except VerifyFailed as failed:
        return ReplayReport(log, False, str(failed))


def plot_logs(paths, out_dir: str | os.PathLike | None = None, *, labels: Sequence[str] | None = None,
              force: bool = False) -> dict:
    """The paper's figures of one or more logs, overlaid: {name: matplotlib Figure}; with
    out_dir, also written there as PNGs (never over existing ones unless force)."""
    from planquad.viz.figures import build_figures, load_logs, plot_logs as write

    paths = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    if out_dir is not None:
        write(paths, out_dir, force=force, labels=labels)
    return build_figures(load_logs(paths, labels=labels))


def render_log(log: str | os.PathLike, output: str | os.PathLike, **options) -> "RenderResult":
    """A video of a logged run (`planquad render`): options width, height, fps, t_start, t_end,
    force, progress. Renders headless through EGL unless MUJOCO_GL says otherwise."""
    from planquad.viz.video import render_log as render

    return render(log, output, **options)
