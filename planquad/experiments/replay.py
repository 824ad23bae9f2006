"""Replay a run log: re-simulate it from its own attachments and prove it bit for bit.

`verify` rebuilds the run from the log alone: the model exactly as simulated (the
MJB attachment), the scenario as given, and the nominal model as resolved (the
metadata), then checks every logged step against the re-simulation and every other
record against the log the re-simulation writes. A log an older release wrote is held to
what that release wrote; one that does not reproduce says so, naming both versions.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import re
import struct
import tempfile

import numpy as np
import orjson

from planquad.errors import LogError, NotResimulable, VerifyFailed
from planquad.experiments.advice import NEGATIVE_THRUST
from planquad.experiments.cut_logs import Expected, short_topic
from planquad.experiments.progress import Meter
from planquad.experiments.tolerance import changes, described, not_provable, summary_deviations, within
from planquad.logs.provenance import nominal_vehicle, run_metadata, written_by
from planquad.logs.reader import RunLog
from planquad.numerics import ENVIRONMENT_KEYS, environment
from planquad.sim.records import STEP_FIELDS, StepBlock
from planquad.version import BEFORE_BRYSON, BEFORE_NAMED_GYM_WARNINGS, RELEASES, __version__


def _numerics_can_explain(logged: StepBlock, replayed: StepBlock) -> bool:
    """Whether another environment's numerics could give these steps: the last bits of the values
    (and so when a run diverges), never the steps' times, k·h in every release."""
    n = min(len(logged), len(replayed))
    return bool(np.array_equal(logged.t[:n], replayed.t[:n]))


def first_difference(logged: StepBlock, replayed: StepBlock) -> str | None:
    """'step i (t = …): field[k] logged … replayed …' for the first unequal value (the earliest
    step; at that step the first field in the log's order), else None; where the command is the
    first to differ (state and reference equal), a note that the law did not compute it (a gym
    agent's episode). The step was the first differing field's in a block of 1,000 before."""
    n = min(len(logged), len(replayed))
    for i0 in range(0, n, 1000):
        i1 = min(i0 + 1000, n)
        found = None              # (row, field order, name, col, logged, replayed)
        for order, (name, (shape, _)) in enumerate(STEP_FIELDS.items()):
            a = getattr(logged, name)[i0:i1].reshape(i1 - i0, -1)
            b = getattr(replayed, name)[i0:i1].reshape(i1 - i0, -1)
            # Bit for bit: equal floats, and NaN where the log holds NaN.
            unequal = ~((a == b) | (np.isnan(a) & np.isnan(b)))
            if unequal.any():
                row, col = np.argwhere(unequal)[0]
                if found is None or row < found[0]:
                    where = f"{name}[{col}]" if shape else name
                    found = (int(row), order, name, where, float(a[row, col]), float(b[row, col]))
        if found is not None:
            row, _, name, where, a_value, b_value = found
            i = i0 + row
            elsewhere = ("; the state and reference there are the re-simulation's, the command is not: it is "
                         "not what the scenario's law computes (a gym agent's episode, whose policy is not in "
                         "the log: docs/gym.md; or a law whose code changed)" if name in ("u", "thrust_cmd")
                         else "")
            return (f"step {i} (t = {logged.t[i]:.4f} s): {where} logged {a_value!r}, "
                    f"re-simulated {b_value!r}{elsewhere}")
    if len(logged) != len(replayed):
        return f"the log holds {len(logged)} steps, the re-simulation {len(replayed)}"
    for name, what in (("signals", "controller signal"), ("states", "controller state"),
                       ("aero", "aerodynamics record"), ("motor", "motor column")):
        a, b = getattr(logged, name), getattr(replayed, name)
        if (a is None) != (b is None):
            return f"the log and the re-simulation disagree on whether the run logs {what}s"
        if a is not None:
            a, b = a[:n], b[:n]
            unequal = ~((a == b) | (np.isnan(a) & np.isnan(b))) if a.shape == b.shape else np.ones((1, 1), bool)
            if unequal.any():
                row, col = np.argwhere(unequal)[0]
                return f"step {row}: {what} {col} differs from the log"
    return None


def without_states(steps: StepBlock) -> StepBlock:
    """The steps as a release before 0.5.0 recorded them: no controller states."""
    return dataclasses.replace(steps, states=None)


BEFORE_STATES = ("0.1.0", "0.2.0", "0.3.0", "0.4.0")     # logs without /planquad/controller_states
BEFORE_PROTOBUF = ("0.1.0", "0.2.0", "0.3.0", "0.4.0", "0.5.0", "0.6.0")   # JSON /planquad/step only


# Summary fields that depend on the machine, not on the run: never compared.
UNPROVABLE = ("wall_time", "real_time_factor")


def verify(path: pathlib.Path, log: RunLog, *, tolerance: float | None = None, trust=None,
           progress=False) -> str:
    """Prove the log: rebuild its plant from its own scenario (MuJoCo compiles the MJCF; the
    attached MJB and XML must equal the rebuilt ones byte for byte, else LogError, exit 2),
    re-simulate as far as the log's steps (plus the one it stopped at), and compare every
    logged step and the summary, re-derived, bit for bit. One line back, or VerifyFailed.

    Where the log records another environment (MuJoCo, numpy, kernels: planquad.numerics)
    and the bits differ, NotProvableHere (exit 3) names both; with `tolerance` the
    re-simulation is judged by its largest deviation per field instead (tolerance.within).
    trust: the modules its scenario may name (planquad.factories.Trust; None: none), held to the
    controller source the log records (a changed one is refused before it is imported).
    progress: of the re-simulation, as fly's (planquad.experiments.progress)."""
    from planquad.experiments.advice import command_watch
    from planquad.experiments.assemble import initial_state, law_for, plant_for
    from planquad.experiments.run import _summary
    from planquad.factories import NO_TRUST
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.metrics import TrackingStats
    from planquad.sim.plant import default_vehicle
    from planquad.sim.sampled import engine_for

    for name in ("scenario.yaml", "model.mjb", "model.xml"):
        if name not in log.attachments:
            raise LogError(f"{path}: the log has no {name} attachment; cannot re-simulate it")
    try:
        text = log.attachments["scenario.yaml"].decode("utf-8")
    except UnicodeDecodeError:
        raise LogError(f"{path}: its scenario.yaml attachment is not UTF-8 text") from None
    refuse_objects(path, text)
    if written_by(log) not in RELEASES:
        raise LogError(f"{path}: the log says planquad {_printable(written_by(log))} wrote it, which is no "
                       f"release of planquad ({', '.join(RELEASES)}); cannot verify a log that misstates "
                       f"its writer")
    nominal = nominal_vehicle(log) or default_vehicle()
    summary = log.summary or {}
    with tempfile.TemporaryDirectory() as folder:
        _unpack_files(path, log, pathlib.Path(folder))
        carried = _require_carried(path, text, pathlib.Path(folder))
        # Named as the run named it: a scenario without `name:` takes its file's stem.
        stem = run_metadata(log).get("scenario", "")
        stem = stem if re.fullmatch(r"[^/\\\s]{1,200}", stem) and stem not in (".", "..") else "scenario"
        scenario = parse_scenario(text, source=f"{path}:scenario.yaml", defaults=nominal,
                                  path=pathlib.Path(folder, f"{stem}.yaml"),
                                  legacy_weights=written_by(log) in BEFORE_BRYSON, writer=written_by(log),
                                  trust=(trust or NO_TRUST).without_files().pinning(summary.get("controller")))
        _require_nominal(path, text, scenario, nominal)
        scenario = dataclasses.replace(scenario, model=nominal)
        law = law_for(scenario)     # a user's controller: its module imported (exit 2, one line, if it can't be)
        plant = plant_for(scenario, law)   # from the scenario and the MJCF: never the log's own MJB
    logged_environment = run_metadata(log)
    found = changes(logged_environment, {"planquad": __version__, **environment()})
    same_model = plant.mjb == log.attachments["model.mjb"] and plant.xml.encode() == log.attachments["model.xml"]
    if not same_model and not any(change.key == "mujoco" for change in found):
        which = "model attachment (model.mjb)" if plant.mjb != log.attachments["model.mjb"] else "model.xml attachment"
        raise LogError(f"{path}: its {which} does not match the plant its scenario describes; the log is "
                       f"not what its scenario flew")
    if not same_model and tolerance is None:
        raise not_provable(path, found, logged_environment, "its model compiles differently under this MuJoCo")
    stats, blocks, watch = TrackingStats(), [], command_watch(scenario)
    # A cut file may end between a block's steps and its other per-step topics: log.steps holds the
    # steps every topic has, the file the step messages it has (the records compared hold them all).
    stepped = len(log.steps) if log.summary is not None else _step_messages(path)
    # As far as the end of the engine's block that holds the step it stopped at (a bomb's 1e6 s: only
    # what was logged, and at most one block more): a sample that diverged went on being stepped to
    # its block's end, and the warnings its reason names are those of the whole block.
    n_steps = _block_end(scenario, max(len(log.steps), stepped))
    meter = Meter(progress, n_steps, desc="verify")

    def sink(block):
        blocks.append(block)
        stats.update(block)
        watch.update(block.thrust_cmd)
        meter.to(meter.done + len(block))

    native = {"native": True, "python": False}.get(summary.get("law"))
    if native is False and not law.native:
        # A law with no native twin ran in Python whatever the engine: native=None lets the steps
        # between a held law's ticks run in C (planquad.sim.native.held: the Python loop's bits,
        # its Outcome.law still "python"); any other such law runs in Python as with False.
        native = None
    if native and not law.native and not hasattr(law, "address"):
        # A law that has no native twin anywhere (a Python controller; a flight computer whose law,
        # filter or gains run in Python: the MPC, a 0.6.0 log's LAPACK filter, the discrete design)
        # cannot have flown natively: the summary claims what no machine could do, so not "not
        # provable here". Only a compiled controller is native on another machine (one with numba).
        because = getattr(law, "not_native_because", None) or "it runs in Python"
        raise VerifyFailed(f"{path}: not reproduced: summary.law: logged 'native', re-derived 'python' "
                           f"({_printable(repr(law))} has no native twin on any machine: "
                           f"{_printable(because, 160, quote=False)})")
    with meter:
        outcome = engine_for(scenario.controller.sampling, warning_field=scenario.warning_field)(
            plant, law, n_steps=n_steps, x0=initial_state(scenario),
            max_position_error=scenario.abort_position_error, sink=sink,
            disturbances=scenario.disturbances, native=native)
    replayed = StepBlock.concat(blocks) if blocks else log.steps.head(0)
    # Where the run's blocks start, and how far it flew: what a log cut short can hold (cut_logs).
    flown = (tuple(int(start) for start in np.cumsum([0] + [len(b) for b in blocks])[:-1]), len(replayed))
    if written_by(log) in BEFORE_STATES:
        replayed = without_states(replayed)
    complete = summary.get("outcome") in ("completed", "diverged", "failed")
    if log.summary is not None and not complete and not (
            summary.get("outcome") == "interrupted"
            and re.fullmatch(r"interrupted by SIG[A-Z]{2,8}", str(summary.get("reason")))):
        # A summary cut short is one a signal ended; any other outcome is one planquad never writes.
        raise VerifyFailed(f"{path}: not reproduced: summary.outcome {_printable(repr(summary.get('outcome')))} "
                           f"with reason {_printable(repr(summary.get('reason')))} is not an outcome planquad "
                           f"writes (completed, diverged, failed, or interrupted by a signal)")
    if log.summary is not None and not complete and len(log.steps) not in (*flown[0], flown[1]):
        # A signal ends a run between the engines' blocks (run.fly's stop, polled at each block's start).
        before = max((start for start in flown[0] if start < len(log.steps)), default=0)
        raise VerifyFailed(f"{path}: not reproduced: summary.outcome 'interrupted' after {len(log.steps)} steps, "
                           f"which is no end of a block of its run (a signal stops a run between blocks: "
                           f"after {before} steps or after {flown[1]})")
    if not complete:
        # Cut short (interrupted, killed, truncated): check the prefix the log holds.
        written = replayed.head(min(len(replayed), stepped))
        replayed = replayed.head(min(len(replayed), len(log.steps)))
    else:
        written = replayed
    def derive() -> dict:
        if complete:
            derived = _summary(scenario, law, outcome, stats, wall=0.0, watch=watch)
        else:   # the metrics of the steps the log holds, its outcome as it says
            held = command_watch(scenario)
            held.update(replayed.thrust_cmd)
            derived = _summary(scenario, law, dataclasses.replace(outcome, status=summary.get("outcome"),
                               reason=summary.get("reason", ""), steps=len(log.steps)), _stats_of(replayed),
                               wall=0.0, watch=held)
        return orjson.loads(orjson.dumps(derived, option=orjson.OPT_SERIALIZE_NUMPY))   # as the log holds it

    difference = first_difference(log.steps, replayed)
    if tolerance is not None and (difference is not None or not same_model):
        # The summary's numbers and outcome, in the shape the log's release wrote it.
        shaped = summary_as_written_by(derive(), written_by(log), log.summary) if log.summary is not None else None
        gaps = (summary_deviations(log.summary, shaped, UNPROVABLE, logged_fields_only=False)
                if log.summary is not None else None)
        line = within(path, tolerance, found, log.steps, replayed, gaps)
        # Within a tolerance the numbers may differ, never the records: an attachment, channel,
        # metadata entry or topic added, dropped or changed is not another MuJoCo's numerics.
        shape = _records_difference(path, log, scenario, plant, law, written, text, carried, flown,
                                    numbers_within=True)
        if shape is not None:
            raise VerifyFailed(f"{path}: not reproduced within {tolerance:g}: {shape}")
        return line.replace("its other records (model, /tf, /scene, metadata) are not compared within a tolerance",
                            "its other records those this run writes (their numbers and the model not compared "
                            "within a tolerance)")
    if difference is not None and found and _numerics_can_explain(log.steps, replayed):
        raise not_provable(path, found, logged_environment, f"its steps differ from the re-simulation here "
                           f"from {difference}")
    if difference is None and log.summary is not None:
        difference = _summary_difference(log.summary,
                                         summary_as_written_by(derive(), written_by(log), log.summary))
    if difference is None:
        difference = _records_difference(path, log, scenario, plant, law, written, text, carried, flown)
    if difference is not None:
        writer = written_by(log)
        older = (f" (the log was written by planquad {writer}; this is planquad {__version__}, whose "
                 f"numerics may differ: re-run the scenario with this version to get a log it verifies)"
                 if writer != __version__ else "")
        raise VerifyFailed(f"{path}: not reproduced: {difference}{older}{_source_changed(summary, law)}")
    proved = "its summary re-derived, " if log.summary is not None else "no summary (cut short), "
    rest = ("every other record equal to " + ("the log this run writes" if log.summary is not None else
                                              "the start of the log this run writes"))
    if written_by(log) != __version__:
        rest += f" as planquad {written_by(log)} wrote it"
    elsewhere = f" (though {described(found)}: the bits agree)" if found else ""
    return (f"{path}: verified: all {len(log.steps)} logged steps reproduced bit for bit, {proved}"
            f"its model rebuilt from its scenario, {rest}{elsewhere}")


def _records_difference(path: pathlib.Path, log: RunLog, scenario, plant, law, replayed: StepBlock,
                        text: str, carried: set[str], flown: tuple[tuple[int, ...], int], *,
                        numbers_within: bool = False) -> str | None:
    """Write the log a run of `scenario` gives (the replayed steps, the log's own summary once it
    is proved, its scenario text and carried files, its recorded library versions and writer) and
    compare the two record by record: the header, every channel (its encoding, schema and
    metadata), message (sequence, times, data), attachment (media type, times, data) and metadata
    entry the given log holds must be one planquad writes there. The given log is read both from
    its start and through its summary, as the indexed readers read it: a log whose two reads
    differ is refused (LogError). A log cut short (no summary) must hold, on each topic, the first
    messages the run writes there, as many as a file of the run cut there holds (cut_logs:
    `flown`, the re-simulation's block starts and steps). With `numbers_within` (verify within a
    tolerance: another MuJoCo's numerics), the records, not their numbers: every attachment but the
    model byte for byte, every channel and metadata entry, and each topic's message count. The
    first difference, else None."""
    from planquad.experiments.run import log_writer
    from planquad.logs.reader import is_finished, log_digest
    from planquad.logs.writer import library

    meta = run_metadata(log)
    environment = {key: value for key, value in meta.items() if key in ENVIRONMENT_KEYS}
    environment["planquad"] = written_by(log)     # a release in RELEASES: the one whose log this is
    files = {name: log.attachments[name] for name in carried}
    given = log_digest(path)
    if is_finished(path):       # as mcap's make_reader, Foxglove and the mcap CLI read it
        try:
            indexed = log_digest(path, indexed=True)
        except Exception as error:   # mcap's reader raises several types for a summary that lies
            raise LogError(f"{path}: cannot be read through its summary ({type(error).__name__}: "
                           f"{_printable(str(error), quote=False)}); the file is not one log") from None
        for kind in given:
            if indexed[kind] != given[kind]:
                raise LogError(f"{path}: read through its summary (as mcap's make_reader, Foxglove and the "
                               f"mcap CLI read it), its {kind} differ from those read from its start; the file "
                               f"is not one log")
    # A release before 0.7.0 wrote JSON steps; 0.7.0 on, protobuf or (--log-encoding json) JSON.
    encoding = "json" if written_by(log) in BEFORE_PROTOBUF else log.step_encoding
    with tempfile.TemporaryDirectory() as folder:
        expected_path = pathlib.Path(folder, "expected.mcap")
        with log_writer(expected_path, scenario, plant, law, text=text, files=files,
                        environment=environment, exclusive=True,
                        states=written_by(log) not in BEFORE_STATES, encoding=encoding) as writer:
            for i in range(0, len(replayed), 16384):
                writer.write_block(replayed.slice(i, i + 16384))
            if log.summary is not None:
                writer.write_summary(log.summary)
        cut = log.summary is None
        expected = log_digest(expected_path, prefix={t: n for t, (n, _) in given["messages"].items()} if cut
                              else None)
        written = Expected(expected_path) if cut else None
    if numbers_within:       # the model compiles differently, the numbers differ: not their bytes
        model = ("model.mjb", "model.xml")
        for digest in (given, expected):
            digest["attachments"] = [a[:4] if a[0] in model else a for a in digest["attachments"]]
            digest["messages"] = {topic: (n, "") for topic, (n, _) in digest["messages"].items()}
    profile, _ = expected["header"]
    if given["header"] != (profile, library(written_by(log))):
        return (f"its MCAP header (profile {_printable(given['header'][0])}, library "
                f"{_printable(given['header'][1])}) is not the one planquad {written_by(log)} writes "
                f"({_printable(profile)}, {_printable(library(written_by(log)))})")
    named = {"attachments": ({a[0]: a[1:] for a in given["attachments"]},
                             {a[0]: a[1:] for a in expected["attachments"]}),
             "metadata": (given["metadata"], expected["metadata"]), "channels": (given["channels"], expected["channels"])}
    for kind, what, one in (("attachments", "attachment", "an"), ("metadata", "metadata record", "a"),
                            ("channels", "channel", "a")):
        held, wanted = named[kind]
        for name in sorted(set(held) | set(wanted)):
            if name not in wanted:
                return f"it holds {one} {what} planquad does not write: {_printable(name)}"
            if name not in held:
                return f"its {what} {_printable(name)} is missing"
            if held[name] != wanted[name]:
                return f"its {what} {_printable(name)} differs from the one this run writes"
    if given["attachments"] != expected["attachments"]:
        return "its attachments are not in the order this run writes them"
    from planquad.logs.format import SCENE_TOPIC, STEP_TOPIC

    stepped = given["messages"].get(STEP_TOPIC, (0, ""))[0] > 0
    for topic in sorted(set(given["messages"]) | set(expected["messages"])):
        (n, digest), (m, wanted) = given["messages"].get(topic, (0, "")), expected["messages"].get(topic, (0, ""))
        # A cut log is a prefix of the file the run writes: /scene goes out when the file is opened,
        # before any step, so a cut log that holds a step holds the whole /scene.
        whole = not cut or (topic == SCENE_TOPIC and stepped)
        more = n != m if whole else n > m
        if more or (digest != wanted and n > 0):
            return (f"its {_printable(topic)} messages ({n}) are not those its steps give ({m}"
                    f"{', other contents' if not more else ''})")
    if cut:     # each topic a prefix of its own: and as long as the cut that left these steps leaves it
        return short_topic({t: n for t, (n, _) in given["messages"].items()}, written,
                           finished=is_finished(path), engine_starts=flown[0], steps_run=flown[1])
    return None


def _block_end(scenario, step: int, block_steps: int = 2000) -> int:
    """The end of the engines' block (block_steps steps, cut at each rotor loss and at the run's
    end: sim.simulate's and SampledLoop.run's schedule) that holds physics step `step`."""
    h = scenario.timestep
    losses = sorted({int(round(loss.at / h)) for loss in scenario.disturbances.rotor_losses()})
    start, n_steps = 0, scenario.n_steps
    while start < n_steps:
        end = min(start + block_steps, n_steps, *(s for s in losses if s > start))
        if end > step:
            return end
        start = end
    return n_steps


def _step_messages(path: pathlib.Path) -> int:
    """The /planquad/step messages the file holds (more than log.steps where a cut file ends between
    a block's steps and its other per-step topics)."""
    from planquad.logs.format import STEP_TOPIC
    from planquad.logs.reader import log_digest

    return log_digest(path)["messages"].get(STEP_TOPIC, (0, ""))[0]


def refuse_objects(path: pathlib.Path, text: str) -> None:
    """NotResimulable (exit 3, one line) for a log whose scenario records a Python object: no
    file holds the object, so no re-simulation from the file can prove (or refute) the run."""
    from planquad.errors import PlanquadError
    from planquad.scenario.objects import not_resimulable
    from planquad.scenario.yaml_lines import read_yaml

    try:
        reasons = not_resimulable(read_yaml(text))
    except (PlanquadError, ValueError, RecursionError):
        return                                   # verify's own reading says what is wrong with it
    if reasons:
        raise NotResimulable(f"{path}: not provable from the file: {'; '.join(reasons)}; re-fly it with "
                             f"planquad.fly(scenario, trajectory=..., controller=...) from the Python that "
                             f"made the object, or give its class a factory (@planquad.factory) and params "
                             f"so that its logs re-simulate")


def _require_nominal(path: pathlib.Path, text: str, scenario, nominal) -> None:
    """LogError (exit 2, one line) unless the nominal model the log's metadata records (model.*, which
    the law is re-designed with) is the one its scenario.yaml resolves to: the fields its `model:`
    block gives, the others its MJCF's (the shipped one, or its model_file), as `planquad run` resolves
    them. Else a log whose scenario says one nominal model verifies the data another one flew."""
    from planquad.scenario.yaml_lines import read_yaml
    from planquad.sim.plant import MODEL_PATH, default_vehicle
    from planquad.vehicle.params import Vehicle

    doc = read_yaml(text)
    block = doc.get("model") if isinstance(doc, dict) else None
    given = set(block) if isinstance(block, dict) else set()
    base = default_vehicle(scenario.model_file or MODEL_PATH)
    for field in dataclasses.fields(Vehicle):
        source = scenario.model if field.name in given else base
        wanted, held = float(getattr(source, field.name)), float(getattr(nominal, field.name))
        if struct.pack("<d", wanted) != struct.pack("<d", held):
            where = f"its model.{field.name}" if field.name in given else f"its model file's (no model.{field.name})"
            raise LogError(f"{path}: its metadata's nominal model.{field.name} {held!r} is not the one its "
                           f"scenario.yaml gives ({where}: {wanted!r}); the log is not what its scenario flew")


def _stats_of(steps: StepBlock):
    from planquad.sim.metrics import TrackingStats

    stats = TrackingStats()
    if len(steps):
        stats.update(steps)
    return stats


MAX_ATTACHMENT_DEPTH = 8     # folders in a carried file's name (planquad writes files/<name>)


def _unpack_files(path: pathlib.Path, log: RunLog, folder: pathlib.Path) -> None:
    """The files the scenario named travel in the log as files/<name>: written under `folder`,
    never outside it."""
    for name, data in log.attachments.items():
        if not name.startswith("files/"):
            continue
        relative = pathlib.PurePosixPath(name[len("files/"):])
        if relative.is_absolute() or ".." in relative.parts or not relative.parts or "\\" in name:
            raise LogError(f"{path}: attachment {_printable(name)} points outside its folder; cannot replay it")
        if "\0" in name or len(relative.parts) > MAX_ATTACHMENT_DEPTH or len(name.encode()) > 1024:
            raise LogError(f"{path}: attachment {_printable(name)} is not a file name planquad writes (a NUL, "
                           f"more than {MAX_ATTACHMENT_DEPTH} folders or 1024 bytes); cannot replay it")
        target = folder.joinpath(*relative.parts)
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        except (OSError, ValueError) as error:
            raise LogError(f"{path}: attachment {_printable(name)} cannot be unpacked "
                           f"({getattr(error, 'strerror', None) or error}); cannot replay it") from None


def _require_carried(path: pathlib.Path, text: str, folder: pathlib.Path) -> set[str]:
    """Every file the attached scenario names must be one the log carries: a plain relative
    name under `folder` (an absolute path or .. would read the replaying machine's files).
    The attachment names (files/<name>) of the files it names."""
    from planquad.scenario.yaml_lines import read_yaml

    try:
        doc = read_yaml(text) or {}
    except Exception:
        return set()                     # parse_scenario reports it, with the line
    if not isinstance(doc, dict):
        return set()
    from planquad.experiments.run import _naming

    # Every field that names a file, as the run that wrote the log carried them (a wind series too).
    named = [(field, block[key]) for field, block, key in _naming(doc)]
    carried = set()
    for field, value in named:
        if value is None:
            continue
        relative = pathlib.PurePosixPath(str(value))
        inside = not relative.is_absolute() and ".." not in relative.parts and \
            folder.joinpath(*relative.parts).is_file()
        if not inside:
            raise LogError(f"{path}: its scenario's {field} names {_printable(str(value))}, which the log "
                           f"does not carry (files/<name>); a log replays from its own attachments only")
        carried.add("files/" + "/".join(relative.parts))
    return carried


def _printable(text: str, limit: int = 80, *, quote: bool = True) -> str:
    """Text from a log, safe for a terminal: control characters escaped, length bounded."""
    shown = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    shown = shown[:limit] + ("…" if len(shown) > limit else "")
    return repr(shown) if quote else shown


BEFORE_NEGATIVE_WARNING = ("0.1.0", "0.2.0", "0.3.0", "0.4.0")    # no negative-thrust warning
# A MuJoCo warning's reason as the sampled engine words it, and as the gym's episode logs of the
# releases in BEFORE_NAMED_GYM_WARNINGS worded it (without the warnings' names).
NAMED_WARNING = re.compile(r"MuJoCo warning: mjWARN_[A-Z]+(?:, mjWARN_[A-Z]+)* in the step before t = ")
UNNAMED_WARNING = "MuJoCo warning in the step before t = "


def summary_as_written_by(derived: dict, version: str, logged: dict | None = None) -> dict:
    """The summary `derived` (as this planquad writes it) in the shape planquad `version` wrote
    it, read off the last commit of each release and pinned by logs each wrote (tests/data):
    0.3.0 added `warnings`; before 0.3.0 the adaptation had no `dg_fraction`; 0.1.0 had no
    controller `type`, `factory`, `params`, `rate` or `delay` and named its step-sampled law
    "sampled". A field this run has that the old release could not have written (a python
    controller, a flight computer's rate or delay in a 0.1.0 log) is kept, so the log fails to
    match it: a version claim never lowers the bar. 0.3.0 wrote the summary as 0.4.0 does;
    before 0.5.0 no warning named a negative thrust command. From 0.3.0 to 0.7.0 the gym's episode
    logs worded a MuJoCo warning's reason without the warnings' names (BEFORE_NAMED_GYM_WARNINGS): where
    the `logged` summary of such a release reads so, the re-derived reason is worded so too (its
    time and state still compared); a 0.8.0 log must name them."""
    derived = _worded_as_logged(derived, version, logged)
    if version in BEFORE_NEGATIVE_WARNING and isinstance(derived.get("warnings"), list):
        derived = {**derived, "warnings": [w for w in derived["warnings"]
                                           if not (isinstance(w, str) and w.startswith(NEGATIVE_THRUST))]}
    if version not in ("0.1.0", "0.2.0"):
        return derived
    shaped = {key: value for key, value in derived.items() if key != "warnings"}
    controller = dict(shaped.get("controller") or {})
    if isinstance(controller.get("adaptation"), dict):
        controller["adaptation"] = {key: value for key, value in controller["adaptation"].items()
                                    if key in ("rates", "rho_bounds")}
    if version == "0.1.0":
        for key, absent in (("type", "tracking"), ("factory", None), ("params", {}), ("rate", None),
                            ("delay", 0.0)):
            if controller.get(key, absent) == absent:
                controller.pop(key, None)
        if controller.get("sampling") == "step" and shaped.get("law") in ("native", "python"):
            shaped["law"] = "sampled"
    if "controller" in shaped:
        shaped["controller"] = controller
    return shaped


def _worded_as_logged(derived: dict, version: str, logged: dict | None) -> dict:
    """derived with its reason "MuJoCo warning: NAMES in the step before t = …" worded "MuJoCo
    warning in the step before t = …" where the log is of a release whose gym wrote that wording
    (BEFORE_NAMED_GYM_WARNINGS) and its own reason reads so; else derived as it is."""
    reason, held = derived.get("reason"), (logged or {}).get("reason")
    if version not in BEFORE_NAMED_GYM_WARNINGS or not isinstance(reason, str) or not isinstance(held, str) \
            or not held.startswith(UNNAMED_WARNING):
        return derived
    named = NAMED_WARNING.match(reason)
    return {**derived, "reason": UNNAMED_WARNING + reason[named.end():]} if named else derived


def _summary_difference(logged: dict, derived: dict) -> str | None:
    """'summary.<field>: logged ..., re-derived ...' for the first field that differs, else None.
    Every field is compared but the wall time and real-time factor (UNPROVABLE); `derived` is in
    the shape the log's release wrote (summary_as_written_by)."""
    for key in sorted(set(logged) | set(derived)):
        if key in UNPROVABLE:
            found = _unprovable_shape(key, logged.get(key, _ABSENT))
            if found:
                return found
            continue
        found = _first_unequal(logged.get(key, _ABSENT), derived.get(key, _ABSENT), f"summary.{key}")
        if found:
            return found
    return None


class _Absent:
    """A field one side does not have (not None: a null field is still a field)."""

    def __repr__(self) -> str:
        return "nothing"


_ABSENT = _Absent()


def _unprovable_shape(key: str, value) -> str | None:
    """The wall time and real-time factor are the machine's, never compared, but they are numbers
    as a run writes them (finite floats >= 0; the factor null where the wall time was 0): a text or
    an object there is not a run's, and `replay` would print it."""
    ok = value is _ABSENT or (type(value) is float and math.isfinite(value) and value >= 0) or (
        key == "real_time_factor" and value is None)
    return None if ok else (f"summary.{key}: logged {_printable(repr(value), 60, quote=False)}, which no run "
                            f"writes (a finite number >= 0)")


def _first_unequal(a, b, where: str) -> str | None:
    """Equal JSON values: of one type (a bool is no number, an int no float) and, for floats, the
    same bits (-0.0 is not 0.0); NaN equals NaN."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            found = _first_unequal(a.get(key, _ABSENT), b.get(key, _ABSENT), f"{where}.{key}")
            if found:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for k, (x, y) in enumerate(zip(a, b)):
            found = _first_unequal(x, y, f"{where}[{k}]")
            if found:
                return found
        return None
    if type(a) is float and type(b) is float and (
            math.isnan(a) and math.isnan(b) or struct.pack("<d", a) == struct.pack("<d", b)):
        return None                      # the same bits, or NaN in both
    if type(a) is type(b) and type(a) is not float and a == b:
        return None
    return f"{where}: logged {_printable(repr(a), 60, quote=False)}, re-derived {_printable(repr(b), 60, quote=False)}"


def _source_changed(summary: dict, law) -> str:
    """A note when a user's controller's source file differs from the one that flew the log."""
    controller = summary.get("controller")      # the log's: any JSON value
    logged = controller.get("source_sha256") if isinstance(controller, dict) else None
    now = getattr(law, "identity", {}).get("source_sha256")
    if isinstance(logged, str) and logged and now and logged != now:
        return (f" (the controller's source has changed since the log was written: sha256 {logged[:12]}… "
                f"then, {now[:12]}… now)")
    return ""
