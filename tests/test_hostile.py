"""Hostile scenario files and damaged logs: refused with a message, never a traceback (issue 8)."""

import os

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from log_records import rebuilt, records, with_summary
from planquad.cli import main

FUZZ_EXAMPLES = int(os.environ.get("PLANQUAD_FUZZ_EXAMPLES", "40"))


def _bomb() -> str:
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 12):
        prev, cur = chr(ord("a") + i - 1), chr(ord("a") + i)
        lines.append(f"{cur}: &{cur} [" + ",".join([f"*{prev}"] * 9) + "]")
    return "plant:\n  actuator:\n" + "\n".join("    " + line for line in lines) + "\ncontroller: {Q: *l}\n"


HOSTILE = {
    "billion laughs": (_bomb().encode(), "more than 64 aliases"),
    "deep nesting": (("trajectory: " + "[" * 100_000 + "]" * 100_000).encode(), "nested deeper"),
    "100 MB": (b'description: "' + b"x" * (100 << 20) + b'"\n', "at most 1048576 bytes"),
    "not UTF-8": ("name: caf\xe9\n".encode("latin-1"), "not UTF-8"),
    "binary": (bytes(range(256)) * 64, "not UTF-8"),
    "python tag": (b'name: !!python/object/apply:os.system ["echo pwned"]\n', "not valid YAML"),
    "NaN": (b"duration: .nan\n", "duration: expected a number"),
    "inf": (b"plant: {mass: .inf}\n", "plant.mass: expected a number"),
    "huge number": (b"duration: 1.0e308\n", "expected at most 100000000 steps"),
    "too many steps": (b"duration: 1.0e6\ntimestep: 1.0e-6\n", "expected at most 100000000 steps"),
    # Bryson's R = 1/F_max²: F_max**2 overflowed (OverflowError), or 1/inf = 0 made R singular (LinAlgError)
    "rotor limit 1e308": (b"plant: {actuator: {thrust_max: 1.0e308}}\n", "Bryson's weights for this vehicle"),
    "motor speed limit 1e308": (b"plant: {actuator: {model: motor, time_constant: 0.05, thrust_coefficient: 1.0e-6, "
                                b"speed_max: 1.0e308}}\n", "Bryson's weights for this vehicle"),
    # 1/e_p² of a hover's 2·arm: ZeroDivisionError; floor(physics / 1e-320 Hz): OverflowError; h**k of
    # a time map's intervals of 1e308 s: OverflowError
    "arm 1e-320": (b"trajectory: {type: hover}\nmodel: {arm: 1.0e-320}\n", "Bryson's weights for this vehicle"),
    "controller rate 1e-320": (b"controller: {rate: 1.0e-320}\n", "controller.rate: expected at least 1e-05 Hz"),
    "sensor rate 1e-320": (b"sensors: {position: {rate: 1.0e-320, std: [0.1, 0.1]}}\n",
                           "sensors.position.rate: expected at least"),
    "retimed duration 1e308": (b"trajectory: {type: retimed, reference: {type: circle}, duration: 1.0e308, "
                               b"rates: [1, 1, 1, 1, 1, 1]}\n", "the time map's polynomials leave the floats"),
    "motor thrust coefficient 1e308": (b"plant: {actuator: {model: motor, time_constant: 0.05, "
                                       b"thrust_coefficient: 1.0e308, speed_max: 2000}}\n",
                                       "Bryson's weights for this vehicle"),
}


def test_motors_of_time_constant_1e308_are_a_diverged_run_not_a_traceback(tmp_path, capsys):
    """lag_compensation's τ_m² Ṫ²/(4T): τ_m**2 raised OverflowError past 1e154; now inf, the run stops."""
    path = tmp_path / "slow.yaml"
    path.write_text("duration: 0.1\nmodel: {mass: 0.03, gravity: 9.81, inertia: 1.43e-5, arm: 0.03}\n"
                    "trajectory: {type: hover, position: [0.0, 1.0]}\n"
                    "plant: {actuator: {model: motor, time_constant: 1.0e308, thrust_coefficient: 4.6e-8, "
                    "speed_max: 2500.0}}\ncontroller: {lag_compensation: true, Q: [1, 1, 1, 1, 1, 1], R: [1, 1]}\n")
    assert main(["run", str(path), "--log", str(tmp_path / "x.mcap")]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "non-finite feedforward" in err, err


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_scenarios_are_refused_with_exit_2(case, tmp_path, capsys):
    data, message = HOSTILE[case]
    path = tmp_path / "hostile.yaml"
    path.write_bytes(data)
    assert main(["run", str(path), "--log", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.mcap").exists()


BASE = {"name": "fuzz", "duration": 0.02, "timestep": 0.001, "integrator": "RK4",
        "trajectory": {"type": "circle", "radius": 1.0, "period": 12.5},
        "model": {"mass": 1.0, "gravity": 1.0, "inertia": 1.0, "arm": 1.0},
        "plant": {"mass": 0.5, "gravity": 1.05, "inertia": 1.7, "arm": 1.01,
                  "actuator": {"time_constant": 0.001, "gain": 0.995}},
        "controller": {"feedback": "lqr", "Q": [10] * 6, "R": [1, 1], "rate": 500, "delay": 0.002},
        "sensors": {"position": {"rate": 500, "std": [0.01, 0.01], "seed": 1},
                    "rate": {"std": 0.01, "bias_walk": 0.01}},
        "estimator": {"type": "kalman", "process_noise_density": [0.001, 0.001, 0.001]},
        "disturbances": [{"type": "dryden", "intensity": [0.1, 0.1], "seed": 2}],
        "initial_state": "reference", "abort": {"position_error": 10.0}}

VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(-5, 5), max_size=7), st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
    st.sampled_from(["RK4", "Euler", "implicit", "none", "lqr", "hover", "figure_eight", "reference"]))


def _paths(tree, prefix=()):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield prefix + (key,)
            yield from _paths(value, prefix + (key,))
    elif isinstance(tree, list):
        for i, value in enumerate(tree):
            yield prefix + (i,)
            yield from _paths(value, prefix + (i,))


PATHS = list(_paths(BASE))


@st.composite
def mutated_scenarios(draw):
    import copy

    tree = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        parent = tree
        try:
            for key in path[:-1]:
                parent = parent[key]
            action = draw(st.sampled_from(["replace", "delete", "add"]))
            if action == "replace":
                parent[path[-1]] = draw(VALUES)
            elif action == "delete" and isinstance(parent, dict):
                parent.pop(path[-1], None)
            elif isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=6))] = draw(VALUES)
        except (KeyError, IndexError, TypeError):
            pass      # an earlier mutation changed the structure under this path
    return tree


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(tree=mutated_scenarios())
def test_mutated_scenarios_run_or_are_refused_never_crash(tree, tmp_path_factory, capsys):
    folder = tmp_path_factory.mktemp("fuzz")
    path = folder / "s.yaml"
    path.write_text(yaml.safe_dump(tree, allow_unicode=True))
    code = main(["run", str(path), "--log", str(folder / "s.mcap")])
    err = capsys.readouterr().err
    assert code in (0, 1, 2)
    assert "Traceback" not in err
    if code:
        assert err.startswith("planquad:")


@pytest.fixture(scope="module")
def good_log(tmp_path_factory) -> bytes:
    folder = tmp_path_factory.mktemp("log")
    path = folder / "s.yaml"
    path.write_text(yaml.safe_dump({**BASE, "duration": 0.5}))
    assert main(["run", str(path), "--log", str(folder / "s.mcap")]) == 0
    return (folder / "s.mcap").read_bytes()


BYTE_EDITS = st.lists(st.tuples(st.sampled_from(["flip", "cut", "insert", "zero"]),
                                st.floats(0, 1), st.integers(1, 64)), min_size=1, max_size=4)


def _damage(data: bytes, edits) -> bytes:
    data = bytearray(data)
    for kind, where, size in edits:
        i = int(where * (len(data) - 1))
        if kind == "flip":
            data[i] ^= 0xFF
        elif kind == "cut":
            del data[i:]
        elif kind == "insert":
            data[i:i] = bytes(size)
        else:
            data[i:i + size] = bytes(len(data[i:i + size]))
        if not data:
            break
    return bytes(data)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(edits=BYTE_EDITS)
def test_damaged_logs_replay_or_are_refused_never_crash(edits, good_log, tmp_path_factory, capsys):
    path = tmp_path_factory.mktemp("bad") / "bad.mcap"
    path.write_bytes(_damage(good_log, edits))
    code = main(["replay", str(path)])
    err = capsys.readouterr().err
    assert code in (0, 2) and "Traceback" not in err


@settings(max_examples=max(FUZZ_EXAMPLES // 8, 3), deadline=None, suppress_health_check=list(HealthCheck))
@given(edits=BYTE_EDITS)
def test_damaged_logs_plot_or_are_refused_never_crash(edits, good_log, tmp_path_factory, capsys):
    folder = tmp_path_factory.mktemp("badplot")
    path = folder / "bad.mcap"
    path.write_bytes(_damage(good_log, edits))
    code = main(["plot", str(path), "-o", str(folder / "figures")])
    err = capsys.readouterr().err
    assert code in (0, 2) and "Traceback" not in err


def _model_variant(tmp_path, name, old, new):
    from conftest import REPO

    text = (REPO / "models" / "planar_quad.xml").read_text()
    assert old in text
    (tmp_path / name).write_text(text.replace(old, new))


def test_a_scenario_may_fly_its_own_mjcf_model(tmp_path, capsys):
    _model_variant(tmp_path, "heavy.xml", 'mass="1" diaginertia="1 1 1"', 'mass="2" diaginertia="3 3 3"')
    (tmp_path / "s.yaml").write_text("duration: 1.0\nmodel_file: heavy.xml\ncontroller: {feedback: none}\n")
    assert main(["run", str(tmp_path / "s.yaml"), "--log", str(tmp_path / "s.mcap")]) == 0
    from planquad.logs.reader import read_log

    log = read_log(tmp_path / "s.mcap")
    assert log.metadata["planquad"]["model.mass"] == "2.0" and log.summary["error"]["max_position_error"] < 1e-9


@pytest.mark.parametrize("file, setup, message", [
    ("/etc/passwd", None, "model_file: /etc/passwd lies outside the scenario's folder"),
    ("passwd", lambda p: (p / "passwd").write_text("root:x:0:0\n"), "expected an MJCF model file (.xml)"),
    ("missing.xml", None, "no such model file"),
    ("notmjcf.xml", lambda p: (p / "notmjcf.xml").write_text("<html></html>"), "not an MJCF file"),
    ("bad.xml", lambda p: _model_variant(p, "bad.xml", 'type="hinge"', 'type="bogus"'),
     "XML Error: invalid keyword: 'bogus'"),
    ("nameless.xml", lambda p: _model_variant(p, "nameless.xml", 'name="rotor2" site="rotor2"',
                                              'name="rotorB" site="rotor2"'), "actuator 'rotor2'"),
])
def test_model_files_are_confined_to_mjcf_and_checked_by_mujoco(tmp_path, capsys, file, setup, message):
    if setup:
        setup(tmp_path)
    (tmp_path / "s.yaml").write_text(f"duration: 1.0\nmodel_file: {file}\n")
    assert main(["run", str(tmp_path / "s.yaml"), "--log", str(tmp_path / "s.mcap")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and not (tmp_path / "s.mcap").exists()
    if file == "bad.xml":
        assert "bad.xml:" in err and "line" in err     # MuJoCo's line, passed on


# Log-structure mutations: the records themselves changed and the file rebuilt as valid MCAP
# (a crafted log, not a damaged one), or its bytes and summary section rearranged. Only re-chunking
# or re-compressing keeps the log what it was; any other change must be refused (2) or fail
# verify (1), never be certified (0).
TOPICS = ["/planquad/step", "/tf", "/scene", "/planquad/summary"]
NAMES = st.sampled_from(["scenario.yaml", "model.xml", "model.mjb", "files/x.csv", "../../etc/passwd",
                         "/etc/passwd", "", "\x1b[2J", "files/../../x"])
PAYLOAD = st.binary(max_size=64) | st.sampled_from([b"{}", b"[]", b"null", b'{"t": 1e308}'])
RECORD_MUTATION = st.one_of(
    st.tuples(st.just("attachment"), st.integers(0, 9), st.sampled_from(["drop", "rename", "replace",
                                                                          "duplicate", "add"]), NAMES, PAYLOAD),
    st.tuples(st.just("attachment_field"), st.integers(0, 9), st.sampled_from(["log_time", "create_time",
                                                                                "media_type"]),
              st.integers(1, 2**63 - 1), st.sampled_from(["text/plain", "", "application/json"])),
    st.tuples(st.just("metadata"), st.sampled_from(["scenario", "model.mass", "model.arm", "planquad",
                                                    "extra"]), st.text(max_size=12) | st.sampled_from(["0.1.0",
                                                                                                       "0.2.0"])),
    st.tuples(st.just("channel"), st.integers(0, 3), st.sampled_from(TOPICS + ["/evil", ""])),
    st.tuples(st.just("channel_metadata"), st.integers(0, 3), st.text(max_size=6), st.text(max_size=6)),
    st.tuples(st.just("header"), st.sampled_from([0, 1]), st.sampled_from(["", "ros1", "planquad 0.1.0",
                                                                           "python mcap 1.6.0", "planquad"])),
    st.tuples(st.just("message"), st.sampled_from(TOPICS), st.floats(0, 1),
              st.sampled_from(["drop", "duplicate", "replace", "later", "extra", "sequence"]), PAYLOAD),
    st.tuples(st.just("summary"), st.sampled_from(["outcome", "reason", "max_position_error", "steps",
                                                   "law", "controller", "warnings", "new"]),
              st.one_of(st.none(), st.integers(-2**63, 2**63 - 1), st.floats(), st.text(max_size=8))),
)
# A downgrade dressed as well as a forger can (metadata, header, summary in the old shape), with a
# forgery on top: a log of an older release is held to what it wrote, never to less.
DOWNGRADE = st.tuples(st.just("downgrade"), st.sampled_from(["0.1.0", "0.2.0"]), RECORD_MUTATION)
# The file itself: bytes or a second MCAP after the footer, the summary section not the data's.
FILE_MUTATION = st.one_of(
    st.tuples(st.just("append"), st.sampled_from(["zeros", "magic", "itself", "forged"]), RECORD_MUTATION),
    st.tuples(st.just("summary_section"), st.sampled_from(["drop chunk index", "repeat chunk index",
                                                           "rename channel", "count", "drop attachment index",
                                                           "repeat attachment index", "drop metadata index",
                                                           "reverse chunk indexes"])),
)


def _mutate(records, mutation):
    import copy

    import orjson

    log = copy.deepcopy(records)
    channels, messages, attachments, metadata = log.channels, log.messages, log.attachments, log.metadata
    kind = mutation[0]
    if kind == "attachment":
        _, i, action, name, payload = mutation
        i %= len(attachments)
        if action == "drop":
            del attachments[i]
        elif action == "rename":
            attachments[i][0] = name
        elif action == "replace":
            attachments[i][2] = payload
        elif action == "duplicate":
            attachments.append(list(attachments[i]))
        else:
            attachments.append([name, "application/octet-stream", payload, 0, 0])
    elif kind == "attachment_field":
        _, i, field, time, media_type = mutation
        at = {"media_type": 1, "log_time": 3, "create_time": 4}[field]
        attachments[i % len(attachments)][at] = media_type if field == "media_type" else time
    elif kind == "metadata":
        _, key, value = mutation
        metadata[0][1][key] = value
    elif kind == "channel":
        _, i, topic = mutation
        old = channels[i][0]
        channels[i] = [topic, *channels[i][1:]]
        for message in messages:
            message[0] = topic if message[0] == old else message[0]
    elif kind == "channel_metadata":
        _, i, key, value = mutation
        channels[i][3] = {**channels[i][3], key: value}
    elif kind == "header":
        _, field, value = mutation
        log.header[field] = value
    elif kind == "message":
        _, topic, where, action, payload = mutation
        on_topic = [k for k, m in enumerate(messages) if m[0] == topic]
        k = on_topic[int(where * (len(on_topic) - 1))]
        if action == "drop":
            del messages[k]
        elif action == "duplicate":
            messages.insert(k, list(messages[k]))
        elif action == "replace":
            messages[k][3] = payload
        elif action == "later":
            messages[k][1] += 1
        elif action == "sequence":
            messages[k][4] = 1 + len(payload)
        else:
            messages.append(["/evil", messages[k][1], messages[k][2], payload, 0])
    elif kind == "summary":
        _, key, value = mutation
        k = next(k for k, m in enumerate(messages) if m[0] == "/planquad/summary")
        summary = orjson.loads(messages[k][3])
        summary[key] = value
        messages[k][3] = orjson.dumps(summary)
    else:
        _, version, then = mutation
        log = _mutate(_dressed(log, version), then)
    return log


def _dressed(log, version):
    """The log as planquad `version` would have written it: its metadata, header and summary."""
    import orjson

    from planquad.experiments.replay import summary_as_written_by

    log.metadata[0][1]["planquad"] = version
    log.header[1] = f"planquad {version}"
    for message in log.messages:
        if message[0] == "/planquad/summary":
            message[3] = orjson.dumps(summary_as_written_by(orjson.loads(message[3]), version))
    return log


def _damaged_file(data: bytes, good_records, mutation) -> bytes:
    """A file mutation of the genuine file `data`."""
    if mutation[0] == "append":
        _, what, forgery = mutation
        return data + {"zeros": lambda: bytes(64), "magic": lambda: data[:8], "itself": lambda: data,
                       "forged": lambda: rebuilt(_mutate(good_records, forgery), after=data)[len(data):]}[what]()
    from mcap.records import AttachmentIndex, Channel, ChunkIndex, MetadataIndex, Statistics

    action = mutation[1]

    def edit(found):
        of = {kind: [r for r in found if isinstance(r, kind)] for kind in (ChunkIndex, AttachmentIndex,
                                                                           MetadataIndex)}
        if action == "drop chunk index":
            found.remove(of[ChunkIndex][-1])
        elif action == "repeat chunk index":
            found.insert(found.index(of[ChunkIndex][0]), of[ChunkIndex][0])
        elif action == "reverse chunk indexes":
            at = found.index(of[ChunkIndex][0])
            found[at:at + len(of[ChunkIndex])] = of[ChunkIndex][::-1]
        elif action == "rename channel":
            at = next(i for i, r in enumerate(found) if isinstance(r, Channel))
            found[at] = Channel(**{**vars(found[at]), "topic": "/planquad/summary"})
        elif action == "count":
            at = next(i for i, r in enumerate(found) if isinstance(r, Statistics))
            found[at] = Statistics(**{**vars(found[at]), "message_count": found[at].message_count + 1})
        elif action == "drop attachment index":
            found.remove(of[AttachmentIndex][0])
        elif action == "repeat attachment index":
            found.insert(found.index(of[AttachmentIndex][0]), of[AttachmentIndex][0])
        else:
            found.remove(of[MetadataIndex][0])
        return found

    return with_summary(data, edit)


@pytest.fixture(scope="module")
def good_records(good_log):
    return records(good_log)


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(chunk_size=st.sampled_from([300, 4096, 1 << 20]), compression=st.sampled_from(["none", "zstd"]))
def test_a_rechunked_log_is_the_same_log_and_verifies(chunk_size, compression, good_records,
                                                      tmp_path_factory, capsys):
    path = tmp_path_factory.mktemp("rechunked") / "s.mcap"
    path.write_bytes(rebuilt(good_records, chunk_size=chunk_size, compression=compression))
    assert main(["replay", str(path), "--verify"]) == 0, capsys.readouterr().err


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(mutation=st.one_of(RECORD_MUTATION, DOWNGRADE, FILE_MUTATION), chunk_size=st.sampled_from([300, 1 << 20]))
@example(mutation=("downgrade", "0.1.0", ("summary", "controller", 4259)), chunk_size=300)   # was a traceback
@example(mutation=("downgrade", "0.1.0", ("message", "/planquad/step", 0.7419743342774506, "drop", b"{}")),
         chunk_size=300)   # was "not provable here" (exit 3) on a CPU without AVX-512
def test_a_log_with_changed_records_is_never_certified(mutation, chunk_size, good_records,
                                                       tmp_path_factory, capsys):
    import copy

    original = rebuilt(good_records, chunk_size=chunk_size)
    if mutation[0] in ("append", "summary_section"):
        data = _damaged_file(original, good_records, mutation)
    else:
        data = rebuilt(_mutate(good_records, mutation), chunk_size=chunk_size)
    if mutation[0] == "downgrade":      # what the forgery changed is measured from the dressed log
        original = rebuilt(_dressed(copy.deepcopy(good_records), mutation[1]), chunk_size=chunk_size)
    if data == original:
        return                          # the mutation changed nothing (a value set to itself)
    path = tmp_path_factory.mktemp("forged") / "s.mcap"
    path.write_bytes(data)
    code = main(["replay", str(path), "--verify"])
    captured = capsys.readouterr()
    err = captured.err
    if mutation[:2] == ("message", "/planquad/summary") and mutation[3] == "drop":
        # Without its summary the log is one cut short (as a run that fails part-way leaves it):
        # verify certifies its steps and the start of its records, and says so.
        assert code in (1, 2) or "no summary (cut short)" in captured.out
        return
    assert code in (1, 2), f"{mutation} was certified: {err}"
    assert "Traceback" not in err and err.startswith("planquad:") and len(err.strip().splitlines()) == 1
