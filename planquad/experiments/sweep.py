"""Monte Carlo and grid sweeps: many uncertain plants, one controller.

Every sample is the scenario's plant with some fields drawn (seeded) or taken from
a grid. Samples run in shards; a shard steps its samples together in a
`mujoco.batch.Batch` under the sampled-data law (planquad.sim.sampled), on this
machine or on the workers of a Dask cluster (planquad.experiments.cluster). A sample's row
depends only on its own values, never on its shard or worker, so the same spec
and seed give the same table however the work is cut; and a sample run alone
(`--export-sample`, then `planquad run`) reproduces its row bit for bit.
"""

from __future__ import annotations

import dataclasses
import math
import signal
from typing import Callable

import numpy as np

from planquad.errors import Interrupted, ScenarioError
from planquad.experiments.progress import Throughput
from planquad.scenario.sweep_spec import PLANT_FIELDS, SEED_FIELD, SweepSpec, is_seed_path

CHECK_POLL = 128        # samples checked between polls of a stop request (1.4 ms each here)
SHARD_SIZE = 500        # samples per shard: ~250 MB of block buffers at most, work to share among workers
KEPT_SAMPLES = 5000     # sample scenarios the check keeps for the shards flown here (~7 kB each for
#                         Case B's: ~35 MB; beyond, a shard builds its own again, ~0.3 ms a sample)

# The result table's columns after the sample index and the varied fields.
METRICS = ("rms_position_error", "max_position_error", "rms_X", "rms_Z", "rms_theta", "max_abs_theta",
           "saturated_steps", "peak_thrust", "steps", "status", "diverged_at", "reason")
SUCCESS = ("completed the scenario's duration without a non-finite state, a MuJoCo warning, or a "
           "position error beyond abort.position_error")


def sample_overrides(scenario, fields: list[str], row: np.ndarray, index: int) -> dict[str, object]:
    """The field paths sample `index` sets: its values, every seeded disturbance's seed for
    disturbances.seed, and sampling: step. Values no file could hold are refused by name."""
    overrides: dict[str, object] = {"controller.sampling": "step"}
    for field, value in zip(fields, row.tolist()):
        if field == SEED_FIELD:
            if not (value == int(value) and value >= 0):
                raise ScenarioError(f"sweep sample {index}: {field} = {value:.6g}, expected a whole "
                                    f"number >= 0")
            seeded = [f"disturbances[{i}].seed" for i, d in enumerate(scenario.disturbances.items)
                      if hasattr(d, "seed")] + [f"sensors.{name}.seed" for name in scenario.sensors.channels()]
            air = getattr(scenario.disturbances, "air", None)
            if air is not None and any(hasattr(source, "seed") for source in air.sources):
                seeded.append("wind.turbulence.seed")     # the wind's turbulence is seeded too
            if not seeded:
                raise ScenarioError(f"sweep: {field} needs a seeded disturbance (random_force, white_force, "
                                    f"sensor_noise, dryden), sensors or wind.turbulence in the scenario")
            overrides.update({path: int(value) for path in seeded})
        elif is_seed_path(field):      # wind.turbulence.seed, disturbances[0].seed, ...: a whole number
            if not (value == int(value) and value >= 0):
                raise ScenarioError(f"sweep sample {index}: {field} = {value:.6g}, expected a whole "
                                    f"number >= 0")
            overrides[field] = int(value)
        elif field in PLANT_FIELDS and not (math.isfinite(value) and value > 0):
            raise ScenarioError(f"sweep sample {index}: {field} = {value:.6g}, expected > 0 "
                                f"(narrow the distribution)")
        else:
            overrides[field] = float(value)
    return overrides


def sample_scenario(scenario, fields: list[str], row: np.ndarray, index: int):
    """The scenario with sample `index`'s values, law sampled per step (planquad.scenario.
    overrides: validated as a file, and its text is the sample's)."""
    from planquad.scenario.overrides import with_overrides

    return with_overrides(scenario, sample_overrides(scenario, fields, row, index),
                          source=f"sweep sample {index}", drop=("sweep",))


@dataclasses.dataclass
class ShardInterrupted:
    """A shard stopped by a signal: the columns of its groups that finished, and the checkpoint
    of the group in flight (planquad.sim.sampled.SampledLoop.checkpoint), to go on from."""

    done: dict[int, dict[str, np.ndarray]]        # group index -> its METRICS columns
    running: int | None = None                     # the group in flight
    checkpoint: dict | None = None


def run_shard(scenario, fields: list[str], values: np.ndarray, first: int, nthread: int = 1,
              on_progress: Callable[[float], None] | None = None,
              stop: Callable[[], bool] | None = None, controller=None,
              resume: ShardInterrupted | None = None, samples: list | None = None,
              ) -> "dict[str, np.ndarray] | ShardInterrupted":
    """Rows first .. first+len(values)−1 of a sweep, as columns (METRICS), or a ShardInterrupted if
    stop() cut it short (`resume` goes on from one, to the same rows bit for bit). Runs where
    it is called: in this process, or on a cluster worker.

    Samples that fly the same law from the same start for the same time (those varying only
    the plant, the rotors, the seeds) step together in one mujoco.batch; a sweep over the
    reference, the controller or the start has one batch per distinct law. `controller`: a
    user's Controller object flown on every sample instead of the scenario's. `samples`: the
    rows' sample scenarios if already built (run_sweep's check built them), else built here."""
    return fly_rows(scenario, fields, values, range(first, first + len(values)), nthread, on_progress, stop,
                    controller, resume, samples)


def fly_rows(scenario, fields: list[str], values: np.ndarray, indices, nthread: int = 1,
             on_progress: Callable[[float], None] | None = None, stop: Callable[[], bool] | None = None,
             controller=None, resume: ShardInterrupted | None = None,
             samples: list | None = None) -> "dict[str, np.ndarray] | ShardInterrupted":
    """Rows `indices` of a sweep (values: their rows of the sample table, in that order), as
    run_shard flies a shard's: the same numbers whichever rows fly together."""
    samples, groups = sample_groups(scenario, fields, values, indices, samples)
    total = sum(s.n_steps for s in samples)
    parts = dict(resume.done) if resume is not None else {}
    for g, members in enumerate(groups):
        if g in parts:
            continue
        restored = resume.checkpoint if resume is not None and resume.running == g else None
        part = _fly_together([samples[i] for i in members], nthread, controller, stop,
                             None if on_progress is None else
                             (lambda steps: on_progress(steps * len(samples) / total)), restored)
        if not isinstance(part, dict) or "rms_X" not in part:      # stopped: where it stands
            return ShardInterrupted(parts, g, part)
        parts[g] = part
    columns: dict[str, np.ndarray] = {}
    for g, members in enumerate(groups):
        for name, column in parts[g].items():
            if name not in columns:
                columns[name] = np.empty(len(samples), dtype=column.dtype if column.dtype != object else object)
            columns[name][members] = column
    return columns


def sample_groups(scenario, fields: list[str], values: np.ndarray, indices,
                  samples: list | None = None) -> tuple[list, list[list[int]]]:
    """The sample scenarios of rows `indices` (values: their rows; `samples`: those scenarios if
    already built), and their groups: the positions of the samples that step together (one
    flight key), in the order they fly."""
    if samples is None or len(samples) != len(values):
        samples = [sample_scenario(scenario, fields, row, int(k)) for k, row in zip(indices, values)]
    groups: dict[str, list[int]] = {}
    for i, sample in enumerate(samples):
        groups.setdefault(_flight_key(sample), []).append(i)
    return samples, list(groups.values())


def _flight_key(sample) -> str:
    """What decides a sample's law, start and length: samples with equal keys share a batch."""
    return repr((sample.trajectory, sample.model, sample.feedback, sample.controller, sample.weights,
                 sample.gain_spacing, sample.duration, sample.timestep, sample.integrator,
                 sample.initial_state, sample.abort_position_error, sample.estimator,
                 # the sensors' channels and rates are the flight computer's design; σ, biases, seeds per sample
                 tuple((name, c.rate) for name, c in sample.sensors.channels().items())))


def _fly_together(samples: list, nthread: int, controller, stop, on_steps, restored: dict | None = None):
    """Samples of one flight key in one SampledLoop: their METRICS columns, or the loop's
    checkpoint if stop() cut it short (`restored`: go on from such a checkpoint)."""
    first = samples[0]
    loop = group_loop(samples, nthread, controller)
    if restored is not None:
        loop.restore(restored)

    def progress(block):
        if on_steps is not None:
            on_steps(len(block.table.t) * len(samples))

    if loop.run(first.n_steps, progress, stop=stop) == "interrupted":
        return loop.checkpoint()
    stats = loop.stats
    rms = stats.rms()
    diverged = loop.diverged_step >= 0
    return {"rms_position_error": stats.rms_position(), "max_position_error": stats.max_position,
            "rms_X": rms[:, 0], "rms_Z": rms[:, 1], "rms_theta": rms[:, 2],
            "max_abs_theta": stats.max_abs[:, 2], "saturated_steps": stats.saturated,
            "peak_thrust": stats.peak, "steps": stats.steps,
            "status": np.where(diverged, "diverged", "ok"),
            "diverged_at": np.where(diverged, loop.diverged_step * first.timestep, np.nan),
            "reason": np.array(loop.reasons, dtype=object)}


def group_loop(samples: list, nthread: int = 1, controller=None):
    """The SampledLoop that flies samples of one flight key together, at their start. Samples
    whose plants differ from the first's in mass and inertia only share its compiled model
    (copied, planquad.sim.plant_family: MuJoCo's compiled model bit for bit, checked)."""
    from planquad.experiments.assemble import ground_of, initial_state, law_for, plant_for
    from planquad.sim.plant_family import alike_but_mass, plant_family
    from planquad.sim.sampled import SampledLoop

    first = samples[0]
    law = law_for(first, controller)
    alike = [s.actuator == first.actuator and s.model_file == first.model_file
             and ground_of(s) == ground_of(first) and alike_but_mass(s.plant, first.plant) for s in samples]
    plants = plant_family([s.plant for s in samples], lambda i: plant_for(samples[i], law, artefacts=False),
                          alike)
    return SampledLoop(plants, law, initial_state(first),
                       max_position_error=first.abort_position_error,
                       disturbances=[s.disturbances for s in samples], nthread=nthread, record=False,
                       sensors=[s.sensors for s in samples], warning_field=first.warning_field)


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """The table: columns "sample", the varied fields, then METRICS; one entry per sample."""

    fields: list[str]
    columns: dict[str, np.ndarray]
    lost: list[str] = dataclasses.field(default_factory=list)   # why each lost shard was lost
    checkpoint: "SweepCheckpoint | None" = None   # what --resume needs, when it was interrupted
    throughput: "Throughput | None" = None        # the steps its samples flew and the seconds it took

    @property
    def steps_per_second(self) -> float | None:
        """Simulated physics steps (over all samples) per second of wall time, or None."""
        return None if self.throughput is None else self.throughput.steps_per_second

    @property
    def values(self) -> np.ndarray:
        return np.stack([self.columns[f] for f in self.fields], axis=1)

    @property
    def ok(self) -> np.ndarray:
        return self.columns["status"] == "ok"

    def to_frame(self):
        """The table as a pandas DataFrame, one row per sample (pip install 'planquad[pandas]')."""
        try:
            import pandas
        except ImportError:
            raise ImportError("to_frame needs pandas: pip install 'planquad[pandas]'") from None
        return pandas.DataFrame({name: list(v) if v.dtype == object else v for name, v in self.columns.items()})

    def summary(self) -> dict:
        status = self.columns["status"]
        ok, flown = self.ok, np.isin(status, ("ok", "diverged"))
        rms, worst = self.columns["rms_position_error"][ok], self.columns["max_position_error"][ok]
        tail = np.sort(rms)[::-1][:max(1, math.ceil(0.05 * len(rms)))] if len(rms) else rms

        def percentiles(v):
            return {f"p{p}": float(np.percentile(v, p)) for p in (50, 90, 99)} if len(v) else {}

        return {"samples": int(len(status)), "flown": int(flown.sum()), "lost": int((status == "lost").sum()),
                "interrupted": int((status == "interrupted").sum()),
                # None when nothing was flown (an interrupted sweep): not "0 %" of nothing.
                "success_rate": float(ok.sum() / flown.sum()) if flown.any() else None, "success": SUCCESS,
                "rms_position_error_percentiles": percentiles(rms),
                "max_position_error_percentiles": percentiles(worst),
                "rms_position_error_cvar95": float(tail.mean()) if len(rms) else None,
                "cvar95": "mean RMS position error of the worst 5 % of the successful samples",
                "saturated_samples": int((self.columns["saturated_steps"][ok] > 0).sum())}


def check_samples(scenario, spec: SweepSpec, stop: Callable[[], bool] | None = None, *,
                  keep: int = 0) -> np.ndarray:
    """spec.draw(), every sample checked (a non-physical value refused by index) before any work.
    `stop` (planquad.experiments.signals) is polled every CHECK_POLL samples (~0.2 s here): once
    it is true the check ends, raising Interrupted (nothing has been flown).
    keep > 0: (values, the first `keep` sample scenarios built), for the shards flown here to fly
    without building them again (each costs ~0.3 ms: its document edited and validated)."""
    values = spec.draw()
    kept = []
    for i, row in enumerate(values):
        if stop is not None and i and i % CHECK_POLL == 0 and stop():
            raise Interrupted(getattr(stop, "signum", None) or signal.SIGINT,
                              f"while checking the sweep's samples ({i} of {len(values)} checked, nothing flown)")
        sample = sample_scenario(scenario, spec.fields, row, i)
        if i < keep:
            kept.append(sample)
    return (values, kept) if keep else values


def run_sweep(scenario, spec: SweepSpec, *, client=None, shard_size: int = SHARD_SIZE, nthread: int = 2,
              retries: int = 2, progress=False, shard_function=None,
              stop: Callable[[], bool] | None = None, controller=None,
              resume: "SweepCheckpoint | None" = None) -> SweepResult:
    """Every sample, in shards of shard_size: here (client None, nthread batch threads) or on a Dask
    client's workers (each shard retried `retries` times; one still failing is reported as lost).
    `controller`: a user's Controller object flown instead of the scenario's (picklable for Dask).

    Once stop() is true the shards not finished get status "interrupted"; the rest stand, and
    SweepResult.checkpoint holds what `resume` needs to finish the sweep to the table an
    uninterrupted one gives, bit for bit (here; shards stopped on Dask start again).
    progress: planquad.experiments.progress (a bar counts samples; a callable hears steps, each
    sample counted as the scenario's n_steps).
    """
    import time

    from planquad.experiments.progress import Meter, check_progress
    from planquad.scenario.overrides import require_described

    check_progress(progress)
    require_described(scenario)
    run = shard_function or run_shard
    extra = {} if controller is None else {"controller": controller}
    # The samples as checked (the first KEPT_SAMPLES, whole shards of them), when their shards fly
    # here through run_shard (a shard_function or a cluster builds its own): the same objects
    # sample_groups would build from the same rows.
    reuse = client is None and shard_function is None
    keep = max(shard_size, KEPT_SAMPLES // shard_size * shard_size) if reuse else 0
    values, kept = check_samples(scenario, spec, stop, keep=keep) if reuse else \
        (check_samples(scenario, spec, stop), [])
    fields, S = spec.fields, len(values)
    starts = range(0, S, shard_size)
    bar = _SampleBar(Meter(progress, S * scenario.n_steps, desc="sweep", unit="sample", scale=scenario.n_steps),
                     S, scenario.n_steps)
    flying = time.perf_counter()
    inputs = sweep_inputs(scenario)
    fingerprint = sweep_fingerprint(scenario, spec, shard_size, controller, inputs)
    if resume is not None:
        check_resumable(resume, inputs, fingerprint)
    shards, lost = dict(resume.finished) if resume is not None else {}, []
    stopped: dict[int, ShardInterrupted] = {}
    lost_shards: set[int] = set()          # flown again on resume
    count = {first: len(values[first:first + shard_size]) for first in starts}
    if client is None:
        for first in starts:
            if first in shards:
                bar.update(count[first])
                kept[first:first + count[first]] = [None] * len(kept[first:first + count[first]])
                continue
            continued = {} if resume is None or first not in resume.interrupted else \
                {"resume": resume.interrupted[first]}
            built = {"samples": kept[first:first + count[first]]} if first + count[first] <= len(kept) else {}
            rows = None if stop is not None and stop() else run(
                scenario, fields, values[first:first + shard_size], first, nthread,
                lambda done: bar.update(min(done, bar.total - bar.n)), stop, **extra, **continued, **built)
            kept[first:first + count[first]] = [None] * len(built.get("samples", ()))   # gone with the shard
            if rows is None or isinstance(rows, ShardInterrupted):
                stopped[first] = rows if rows is not None else continued.get("resume")
                shards[first] = _unflown_rows(count[first], "interrupted", "interrupted")
            else:
                shards[first] = rows
            bar.update(first + count[first] - bar.n)      # a shard whose samples all failed ends early
    else:
        from planquad.experiments.cluster import gather_shards, require_shippable

        require_shippable(scenario)
        jobs = {first: (scenario, fields, values[first:first + shard_size], first)
                + ((1, None, None, controller) if controller is not None else ()) for first in starts}
        jobs = {first: job for first, job in jobs.items() if first not in shards}
        for first, outcome in gather_shards(client, run, jobs, retries=retries, stop=stop):
            if outcome is None or isinstance(outcome, ShardInterrupted):
                stopped[first] = None                  # on a cluster: the shard starts again
                shards[first] = _unflown_rows(count[first], "interrupted", "interrupted")
                continue                               # and the bar shows only what was flown
            elif isinstance(outcome, BaseException):
                why = f"{type(outcome).__name__}: {outcome}"
                lost.append(f"samples {first}..{first + count[first] - 1}: {why}")
                lost_shards.add(first)
                outcome = _unflown_rows(count[first], "lost", f"shard lost: {why}")
            shards[first] = outcome
            bar.update(count[first])
    bar.close(finished=not stopped and not lost)
    columns = {"sample": np.arange(S), **{f: values[:, k] for k, f in enumerate(fields)}}
    for name in METRICS:
        columns[name] = np.concatenate([shards[first][name] for first in starts])
    flown = columns["steps"][columns["steps"] >= 0]
    throughput = Throughput(int(flown.sum()), time.perf_counter() - flying)
    checkpoint = None
    if stopped:
        finished = {first: rows for first, rows in shards.items() if first not in stopped.keys() | lost_shards}
        checkpoint = SweepCheckpoint(fingerprint, finished,
                                     {first: ck for first, ck in stopped.items() if ck is not None}, inputs)
    return SweepResult(fields, columns, lost, checkpoint, throughput)


class _SampleBar:
    """The sweep's count of samples done (fractions as shards report their steps), fed to a
    Meter in steps (planquad.experiments.progress): the bar counts samples, a callback steps."""

    def __init__(self, meter, total: int, steps_per_sample: int):
        self.meter, self.total, self.n, self.per = meter, total, 0.0, steps_per_sample
        meter.to(0)          # the bar drawn from the start (a callback hears nothing yet)

    def update(self, samples: float) -> None:
        self.n = min(self.n + max(samples, 0.0), self.total)
        self.meter.to(round(self.n * self.per))

    def close(self, *, finished: bool = False) -> None:
        self.meter.close(finished=finished)


def sweep_fingerprint(scenario, spec: SweepSpec, shard_size: int, controller=None,
                      inputs: dict | None = None) -> str:
    """What a checkpoint must have been made by to be resumed: the scenario's text and the
    content of every file it names (sweep_inputs), the spec, the shard size and the
    controller's identity (SHA-256)."""
    import hashlib

    inputs = sweep_inputs(scenario) if inputs is None else inputs
    identity = "" if controller is None else repr(sorted(_identity(controller).items()))
    text = "\0".join([scenario.text, repr(spec), str(shard_size), identity,
                      repr(sorted((field, entry["sha256"]) for field, entry in inputs.items()))])
    return hashlib.sha256(text.encode()).hexdigest()


def sweep_inputs(scenario) -> dict[str, dict[str, str]]:
    """What the sweep reads: {"scenario" or the field naming a file (trajectory.file,
    model_file): {"path", "sha256"}}: the scenario's text and the bytes of each file it names,
    so that a resume (and the sweep's summary) can tell which of them changed."""
    import hashlib

    from planquad.experiments.run import MAX_CARRIED_BYTES, named_files
    from planquad.files import read_regular_file

    inputs = {"scenario": {"path": str(scenario.source),
                           "sha256": hashlib.sha256(scenario.text.encode()).hexdigest()}}
    for field, path in named_files(scenario):
        try:
            data = read_regular_file(path, MAX_CARRIED_BYTES, what="file the scenario names")
        except OSError as error:
            raise ScenarioError(f"{field}: cannot read {path} ({error.strerror or error})") from None
        inputs[field] = {"path": str(path), "sha256": hashlib.sha256(data).hexdigest()}
    return inputs


def check_resumable(checkpoint: "SweepCheckpoint", inputs: dict, fingerprint: str) -> None:
    """CheckpointError unless the checkpoint was made by this sweep from these inputs: the
    first input whose content changed is named, then any other difference (the spec, the
    shard size, the controller)."""
    from planquad.errors import CheckpointError

    fields = ["scenario"] + sorted((set(inputs) | set(checkpoint.inputs)) - {"scenario"})
    for field in fields:          # the scenario first: the files it names follow from its text
        then, now = checkpoint.inputs.get(field), inputs.get(field)
        if then is None or now is None or then.get("sha256") != now["sha256"]:
            named = f"{'the scenario' if field == 'scenario' else field} {now['path'] if now else ''}".strip()
            change = ("was not read then" if then is None else "is not read now" if now is None else
                      f"changed (SHA-256 {then.get('sha256', '')[:12]}... then, {now['sha256'][:12]}... now)")
            raise CheckpointError(f"{named} {change} since the sweep was interrupted; resume it with the "
                                  f"inputs it was started with, or start again with --force")
    if checkpoint.fingerprint != fingerprint:
        raise CheckpointError("the checkpoint is of another sweep (its spec, shard size or controller "
                              "differ); resume it with the --samples, --seed, --shard-size and --set it was "
                              "started with (the command the interrupted sweep printed)")


def _identity(controller) -> dict:
    from planquad.controllers.python_law import identity

    return identity(controller)


@dataclasses.dataclass
class SweepCheckpoint:
    """An interrupted sweep: the rows of the shards that finished, and where each stopped shard
    stands (planquad.experiments.sweep_outputs writes and reads it as checkpoint.npz)."""

    fingerprint: str
    finished: dict[int, dict[str, np.ndarray]]
    interrupted: dict[int, ShardInterrupted]
    inputs: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)   # sweep_inputs


def _unflown_rows(count: int, status: str, reason: str) -> dict[str, np.ndarray]:
    """Rows of samples with no result (status "lost" or "interrupted"): NaN metrics, counts −1."""
    rows = {name: np.full(count, np.nan) for name in METRICS}
    rows["saturated_steps"] = rows["steps"] = np.full(count, -1)
    rows["status"] = np.full(count, status)
    rows["reason"] = np.full(count, reason, dtype=object)
    return rows


def sample_yaml(scenario, fields: list[str], row: np.ndarray, index: int, *, files: str | None = None) -> str:
    """Sample `index` as a scenario file of its own (sampling: step, no sweep block): run with
    `planquad run`, it reproduces the sweep's row bit for bit. The files it names (a CSV, a
    model_file) keep their names, relative to the scenario's folder; files: a folder name, the
    names become files/<name> (the files sample_files copies there, beside the exported file:
    a scenario reads files in its own folder and below only)."""
    from planquad.experiments.run import _naming
    from planquad.scenario.overrides import document, set_fields, to_text

    overrides = sample_overrides(scenario, fields, row, index)
    sample_scenario(scenario, fields, row, index)       # refuse what the sweep would refuse
    overrides["name"] = f"{scenario.name}-sample-{index}"
    doc = document(scenario)
    if files is not None:
        for (field, block, key), name in zip(_naming(doc), sample_files(scenario, files)):
            block[key] = name
    from planquad.printable import printable      # one comment line, whatever the file's name holds

    header = (f"# Sample {index} of the sweep in {printable(scenario.source, None)}: "
              + ", ".join(f"{f} = {int(v) if is_seed_path(f) else v!r}" for f, v in zip(fields, row.tolist()))
              + "\n")
    return to_text(set_fields({k: v for k, v in doc.items() if k not in ("sweep", "log")}, overrides),
                   header=header)


def sample_files(scenario, files: str) -> dict[str, bytes]:
    """The files an exported sample names (sample_yaml's files=): files/<name> -> their bytes,
    each a regular file of at most planquad.experiments.run.MAX_CARRIED_BYTES, in the order the
    scenario names them (two of one name told apart by their field, as a log carries them)."""
    import pathlib

    from planquad.experiments.run import _carried, named_files

    copied = {}
    for field, source in named_files(scenario):
        name = source.name
        if f"{files}/{name}" in copied:
            name = f"{field.replace('.', '_')}_{name}"
        copied[f"{files}/{name}"] = _carried(pathlib.Path(source), field)
    return copied
