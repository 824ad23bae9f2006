"""A log is evidence (end to end): hostile logs never crash or read outside, verify proves the
whole log, outputs are never written through links or shared between runs."""

import io
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader

from conftest import REPO, logged_run, planquad, verify_here
from log_records import Records, rebuilt, records, with_summary
from planquad.logs.reader import read_log
from planquad.logs.writer import RunLogWriter

SCENARIO = """\
name: evidence
duration: 1.0
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
"""


@pytest.fixture(scope="module")
def genuine(tmp_path_factory) -> pathlib.Path:
    return logged_run(tmp_path_factory.mktemp("evidence"), "evidence", SCENARIO)


def forge(source: pathlib.Path, target: pathlib.Path, *, steps=None, summary=None, attachments=None,
          metadata=None) -> pathlib.Path:
    """A copy of a log through the writer, with some of its parts replaced."""
    log = read_log(source)
    parts = {**log.attachments, **(attachments or {})}
    with RunLogWriter(target, scenario_name=log.metadata["planquad"]["scenario"],
                      scenario_text=parts.pop("scenario.yaml").decode(), model_xml=parts.pop("model.xml").decode(),
                      model_mjb=parts.pop("model.mjb"), reference_path=np.zeros((2, 2)), arm=1.0,
                      metadata={k: v for k, v in {**log.metadata["planquad"], **(metadata or {})}.items()
                                if k != "scenario"}, attachments=parts) as writer:
        writer.write_block(log.steps if steps is None else steps)
        writer.write_summary(log.summary if summary is None else summary)
    return target


def one_line(result) -> str:
    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


def test_a_genuine_log_is_proved_whole(genuine):
    result = planquad("replay", genuine, "--verify")
    assert result.returncode == 0, result.stderr
    assert "its summary re-derived, its model rebuilt from its scenario" in result.stdout


def test_a_forged_summary_fails_verify_naming_the_field(genuine, tmp_path):
    summary = read_log(genuine).summary
    forged = {**summary, "error": {**summary["error"], "max_position_error": 0.001}}
    result = planquad("replay", forge(genuine, tmp_path / "f.mcap", summary=forged), "--verify")
    assert result.returncode == 1
    assert "summary.error.max_position_error: logged 0.001" in one_line(result)
    claimed = {**summary, "outcome": "diverged", "reason": "made up"}
    result = planquad("replay", forge(genuine, tmp_path / "g.mcap", summary=claimed), "--verify")
    assert result.returncode == 1 and "summary.outcome" in one_line(result)


def test_a_swapped_scenario_fails_verify(genuine, tmp_path):
    nominal = SCENARIO.replace("plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, ", "plant: {")
    result = planquad("replay", forge(genuine, tmp_path / "s.mcap", attachments={"scenario.yaml": nominal.encode()}),
                      "--verify")
    assert result.returncode == 2 and "does not match the plant its scenario describes" in one_line(result)


def test_mutated_model_binaries_never_reach_mujoco(genuine, tmp_path):
    """The attack that crashed MuJoCo (one int32 of the MJB changed) is now a one-line refusal,
    and render never reads the MJB at all."""
    mjb = bytearray(read_log(genuine).attachments["model.mjb"])
    rng = np.random.default_rng(7)
    for trial in range(6):
        mutated = bytearray(mjb)
        at = int(rng.integers(64, len(mjb) - 4)) // 4 * 4
        mutated[at:at + 4] = int(rng.integers(-2**31, 2**31)).to_bytes(4, "little", signed=True)
        log = forge(genuine, tmp_path / f"m{trial}.mcap", attachments={"model.mjb": bytes(mutated)})
        result = planquad("replay", log, "--verify")
        assert result.returncode == 2 and "model.mjb" in one_line(result), result.returncode


def test_a_log_naming_a_file_outside_itself_reads_nothing(genuine, tmp_path):
    hostile = SCENARIO + "trajectory: {type: csv, file: /etc/passwd}\n"
    result = planquad("replay", forge(genuine, tmp_path / "r.mcap", attachments={"scenario.yaml": hostile.encode()}),
                      "--verify")
    line = one_line(result)
    assert result.returncode == 2 and "which the log does not carry" in line and "root:" not in result.stdout + line
    escaping = forge(genuine, tmp_path / "e.mcap", attachments={"files/../../x.csv": b"t,X,Z\n"})
    assert "points outside its folder" in one_line(planquad("replay", escaping, "--verify"))


WIND_SERIES = """\
name: series
duration: 0.2
trajectory: {type: hover, position: [0.0, 2.0]}
model: {mass: 0.5, gravity: 9.81, inertia: 0.00368, arm: 0.17}
plant: {actuator: {time_constant: 0.02, thrust_max: 6.0}}
aerodynamics: {preset: half_kg}
wind: {mean: [1.0, 0.0], series: {file: wind.csv}}
"""


def test_a_wind_series_travels_in_its_log_and_a_forged_one_reads_nothing(tmp_path):
    """wind.series.file is a file a scenario names, as a CSV trajectory's: carried in the log,
    replayed from it (a genuine log verifies), and a log naming another file reads nothing."""
    (tmp_path / "wind.csv").write_text("t,w_X,w_Z\n0,0,0\n0.5,1,0\n")
    genuine = logged_run(tmp_path, "series", WIND_SERIES)
    result = planquad("replay", genuine, "--verify")
    assert result.returncode == 0, result.stderr
    hostile = WIND_SERIES.replace("file: wind.csv", "file: /etc/passwd")
    forged = forge(genuine, tmp_path / "f.mcap", attachments={"scenario.yaml": hostile.encode()})
    result = planquad("replay", forged, "--verify")
    line = one_line(result)
    assert result.returncode == 2 and "wind.series.file" in line and "which the log does not carry" in line
    assert "root:" not in result.stdout + line


def test_verify_re_simulates_only_as_far_as_the_log(genuine, tmp_path):
    """A log claiming a 1e5 s scenario (1e8 steps, the limit) but holding 1000 steps is checked in seconds."""
    long = SCENARIO.replace("duration: 1.0", "duration: 100000.0")
    log = forge(genuine, tmp_path / "long.mcap", attachments={"scenario.yaml": long.encode()})
    result = planquad("replay", log, "--verify", timeout=60)
    assert result.returncode == 1 and "the log holds 1000 steps" in one_line(result)


def test_logs_are_never_written_through_links_or_over_folders(tmp_path):
    (tmp_path / "s.yaml").write_text(SCENARIO)
    target = tmp_path / "victim.txt"
    link = tmp_path / "link.mcap"
    link.symlink_to(target)                                  # dangling
    for force in ([], ["--force"]):
        result = planquad("run", tmp_path / "s.yaml", "--log", link, *force)
        assert result.returncode == 2 and "symbolic link" in one_line(result)
    assert not target.exists()
    folder = tmp_path / "folder.mcap"
    folder.mkdir()
    result = planquad("run", tmp_path / "s.yaml", "--log", folder, "--force")
    assert result.returncode == 2 and "not a regular file" in one_line(result)
    assert folder.is_dir() and not (tmp_path / "folder.mcap.incomplete").exists()


def test_two_runs_to_one_log_never_share_the_file(tmp_path):
    (tmp_path / "s.yaml").write_text(SCENARIO.replace("duration: 1.0", "duration: 3.0"))
    log = tmp_path / "one.mcap"
    runs = [subprocess.Popen([sys.executable, "-m", "planquad.cli", "run", tmp_path / "s.yaml", "--log", log],
                             cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for _ in range(2)]
    codes = sorted(run.wait(timeout=120) for run in runs)
    assert codes == [0, 2]                                   # one wrote it, the other was refused
    assert planquad("replay", log, "--verify").returncode == 0


@pytest.mark.parametrize("model, message", [
    ('<mujoco><worldbody><replicate count="10000000"><body/></replicate></worldbody></mujoco>',
     "<replicate> is not accepted"),
    ('<mujoco><include file="/etc/passwd"/></mujoco>', "<include> is not accepted"),
    ('<!DOCTYPE m [<!ENTITY a "aaaa">]><mujoco/>', "DTD or entity"),
    ('<mujoco><asset><texture name="t" builtin="flat" width="100000" height="100000"/></asset></mujoco>',
     "expected a whole number of pixels up to 4096"),
    ('<mujoco><size memory="20G"/></mujoco>', '<size memory="20G">: at most 1024 MiB'),
    ('<mujoco><size nconmax="2000000000"/></mujoco>', "at most 100000"),
    ('<mujoco><custom><numeric name="n" size="2000000000"/></custom></mujoco>', "at most 100000"),
    ('<mujoco><asset><hfield name="h" nrow="60000" ncol="60000" size="1 1 1 1"/></asset></mujoco>',
     "at most 16777216 samples"),
    ('<mujoco><asset><mesh name="m" builtin="plate" params="100000 100000"/></asset></mujoco>',
     "each parameter at most 64"),
    # each element within its bound, together past 8 GB of memory before MuJoCo's compiler gave up
    ("<mujoco><asset>" + "".join(f'<texture name="t{i}" builtin="checker" width="4096" height="4096"/>'
                                 for i in range(40)) + "</asset></mujoco>", "ask for about 15360 MiB"),
    ("<mujoco><asset>" + "".join(f'<hfield name="h{i}" nrow="4096" ncol="4096" size="1 1 1 1"/>'
                                 for i in range(60)) + "</asset></mujoco>", "expected at most 1024 MiB"),
    ("<mujoco><custom>" + "".join(f'<numeric name="n{i}" size="100000"/>' for i in range(3000))
     + "</custom></mujoco>", "expected at most 1024 MiB"),
    ('<mujoco><size nuser_geom="100000"/><worldbody>' + '<geom size="0.1"/>' * 9000 + "</worldbody></mujoco>",
     "user data and keyframes ask for"),
    ("<mujoco><asset>" + "".join(f'<mesh name="m{i}" builtin="plate" params="64 64"/>' for i in range(4000))
     + "</asset></mujoco>", "expected at most 1024 MiB"),
])
def test_model_files_that_read_outside_or_explode_are_refused_before_mujoco(tmp_path, model, message):
    (tmp_path / "bomb.xml").write_text(model)
    (tmp_path / "s.yaml").write_text("duration: 1.0\nmodel_file: bomb.xml\n")
    result = planquad("check", tmp_path / "s.yaml", timeout=30)
    assert result.returncode == 2 and message in one_line(result)


@pytest.mark.parametrize("option, message", [
    (["--fps", "1e9"], "fps: expected a number in (0, 240]"),
    (["--width", "100000"], "from 2 to 4096"),
])
def test_render_refuses_sizes_that_would_exhaust_memory(genuine, tmp_path, option, message):
    result = planquad("render", genuine, "-o", tmp_path / "v.mp4", "--no-progress", *option)
    assert result.returncode == 2 and message in one_line(result)


def test_a_log_the_disk_cannot_hold_is_refused_before_any_work(tmp_path, monkeypatch):
    import shutil

    import planquad
    import planquad.experiments.run as run

    scenario = planquad.parse_scenario(SCENARIO)
    monkeypatch.setattr(run.shutil, "disk_usage", lambda _: shutil._ntuple_diskusage(10**9, 10**9 - 1000, 1000))
    with pytest.raises(planquad.PlanquadError, match=r"takes about 0.0003 GB and .* has 1e-06 GB free"):
        planquad.fly(scenario, log=tmp_path / "big.mcap")
    assert not (tmp_path / "big.mcap").exists()


def test_a_video_cut_short_by_a_file_size_limit_is_an_error_not_a_success(genuine, tmp_path):
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (10_000, 10_000))

    result = subprocess.run([sys.executable, "-m", "planquad.cli", "render", str(genuine), "-o",
                             str(tmp_path / "v.mp4"), "--no-progress"], cwd=REPO, capture_output=True, text=True,
                            timeout=120, preexec_fn=limit)
    assert result.returncode == 2 and "incomplete or unreadable" in one_line(result)
    assert not (tmp_path / "v.mp4").exists() and not list(tmp_path.glob(".*partial*"))


# --- The file every reader reads (issue 22, item 4): exactly one MCAP, its summary the data
# section's, every record compared whatever release the log names.

WEIGHTED = SCENARIO + "controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n"   # the same run in every release


@pytest.fixture(scope="module")
def weighted(tmp_path_factory) -> pathlib.Path:
    # JSON steps: the records of the releases before 0.7.0 that the tests dress it as
    return logged_run(tmp_path_factory.mktemp("weighted"), "weighted", WEIGHTED, "--log-encoding", "json")


def _ten_line_read(data: bytes) -> tuple[list, list]:
    """The steps and summaries the docs' ten-line reader (mcap's make_reader) reads."""
    import io
    import json

    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    reader = make_reader(io.BytesIO(data), decoder_factories=[DecoderFactory()])
    steps = [step for *_, step in reader.iter_decoded_messages(topics=["/planquad/step"])]
    summary = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=["/planquad/summary"])]
    return steps, summary


_verify = verify_here      # replay --verify in this process (conftest)


def _forged(log: Records) -> Records:
    """The run made better: every step's X put on its reference, the summary claiming 1 mm."""
    import copy

    import orjson

    from planquad.logs import step_proto

    log = copy.deepcopy(log)
    for message in log.messages:
        if message[0] == "/planquad/step":     # a planquad.Step, edited in place: the same layout
            value = np.frombuffer(message[3], dtype=step_proto.DTYPE).copy()
            value["x"][0, 0] = value["x_ref"][0, 0]
            message[3] = value.tobytes()
        elif message[0] == "/planquad/summary":
            value = orjson.loads(message[3])
            value["error"]["max_position_error"] = 0.001
            message[3] = orjson.dumps(value)
    return log


def _edit(log: Records, **changes) -> Records:
    import copy

    log = copy.deepcopy(log)
    for name, change in changes.items():
        change(getattr(log, name))
    return log


def _write(tmp_path, name: str, data: bytes) -> pathlib.Path:
    (tmp_path / name).write_bytes(data)
    return tmp_path / name


def test_a_rebuilt_copy_of_every_record_verifies(genuine, tmp_path, capsys):
    """The forgeries below are made with these tools: unchanged, they give a log that verifies."""
    code, out, err = _verify(_write(tmp_path, "copy.mcap", rebuilt(records(genuine.read_bytes()))), capsys)
    assert code == 0 and "every other record equal to the log this run writes" in out, err


@pytest.mark.parametrize("tail", ["zeros", "magic", "itself"])
def test_bytes_after_the_footer_are_refused(genuine, tmp_path, capsys, tail):
    data = genuine.read_bytes()
    data += {"zeros": bytes(100), "magic": data[:8], "itself": data}[tail]
    code, _, err = _verify(_write(tmp_path, "tail.mcap", data), capsys)
    assert code == 2 and "after the end of its MCAP" in err


def test_a_forged_mcap_appended_is_what_indexed_readers_read_and_verify_refuses(genuine, tmp_path, capsys):
    data = genuine.read_bytes()
    forged = _forged(records(data))
    polyglot = rebuilt(forged, after=data)
    steps, summary = _ten_line_read(polyglot)
    # The indexed reader of the docs, Foxglove's and the mcap CLI's kind, reads the forged run...
    assert summary[0]["error"]["max_position_error"] == 0.001
    assert all(s.x[0] == s.x_ref[0] for s in steps) and len(steps) == len(read_log(genuine).steps)
    # ...where planquad's reader from the start would read the genuine one: refused, one line.
    code, _, err = _verify(_write(tmp_path, "polyglot.mcap", polyglot), capsys)
    assert code == 2 and "after the end of its MCAP" in err
    # A run cut short (no footer) with a forged run appended: no more certified.
    cut = data[:len(data) // 2]
    code, _, err = _verify(_write(tmp_path, "cut_polyglot.mcap", rebuilt(forged, after=cut)), capsys)
    assert code == 2 and "cannot read the log" in err


def test_a_reader_from_the_start_and_the_indexed_reader_are_compared(genuine, tmp_path, capsys, monkeypatch):
    """The second line of defence: were the layout check to let the appended forgery through (a
    reader stopping at the first footer, as mcap's StreamReader does), verify's comparison of the
    two reads refuses it."""
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    import planquad.logs.reader as reader

    def lenient(f, **limits):
        f.seek(0)
        for record in StreamReader(f).records:
            if isinstance(record, DataEnd):
                return
            yield record

    data = genuine.read_bytes()
    path = _write(tmp_path, "polyglot.mcap", rebuilt(_forged(records(data)), after=data))
    monkeypatch.setattr(reader, "walk", lenient)
    code, _, err = _verify(path, capsys)
    assert code == 2 and "read through its summary" in err and "its messages differ from those read from its " \
                                                                 "start" in err


def _summary_edit(action):
    from mcap.records import AttachmentIndex, Channel, ChunkIndex, MetadataIndex, Statistics

    def edit(found):
        first = {kind: next(r for r in found if isinstance(r, kind))
                 for kind in (ChunkIndex, AttachmentIndex, MetadataIndex, Channel, Statistics)}
        if action == "a chunk not indexed":
            found.remove([r for r in found if isinstance(r, ChunkIndex)][-1])
        elif action == "an index pointing at a chunk twice":
            found.insert(found.index(first[ChunkIndex]), first[ChunkIndex])
        elif action == "a channel renamed in the summary":
            found[found.index(first[Channel])] = Channel(**{**vars(first[Channel]), "topic": "/other"})
        elif action == "statistics":
            at = found.index(first[Statistics])
            found[at] = Statistics(**{**vars(found[at]), "message_count": found[at].message_count - 1})
        elif action == "an attachment not indexed":
            found.remove(first[AttachmentIndex])
        elif action == "an attachment indexed twice":
            found.insert(found.index(first[AttachmentIndex]), first[AttachmentIndex])
        else:
            found.remove(first[MetadataIndex])
        return found
    return edit


@pytest.mark.parametrize("action, message", [
    ("a chunk not indexed", "chunk indexes ({fewer}) are not the {chunks} chunk"),
    ("an index pointing at a chunk twice", "chunk indexes ({more}) are not the {chunks} chunk"),
    ("a channel renamed in the summary", "summary's channels are not those of its data section"),
    ("statistics", "statistics do not count its data section"),
    ("an attachment not indexed", "attachment indexes (2) are not the 3"),
    ("an attachment indexed twice", "attachment indexes (4) are not the 3"),
    ("a metadata record not indexed", "metadata indexes (0) are not the 1"),
])
def test_a_summary_that_is_not_the_data_sections_is_refused(genuine, tmp_path, capsys, action, message):
    data = genuine.read_bytes()
    chunks = make_reader(io.BytesIO(data)).get_summary().statistics.chunk_count
    message = message.format(chunks=chunks, fewer=chunks - 1, more=chunks + 1)
    edited = with_summary(data, _summary_edit(action))
    if action == "a chunk not indexed":     # the indexed readers miss the steps of the last chunk
        assert 0 < len(_ten_line_read(edited)[0]) < len(read_log(genuine).steps)
    code, _, err = _verify(_write(tmp_path, "summary.mcap", edited), capsys)
    assert code == 2 and message in err, err


def test_two_attachments_of_one_name_are_refused(genuine, tmp_path, capsys):
    log = records(genuine.read_bytes())
    twice = _edit(log, attachments=lambda a: a.append(list(a[0])))
    code, _, err = _verify(_write(tmp_path, "twice.mcap", rebuilt(twice)), capsys)
    assert code == 2 and "two attachments named 'scenario.yaml'" in err


@pytest.mark.parametrize("change, message", [
    ({"header": lambda h: h.__setitem__(1, "planquad 0.3.1")}, "its MCAP header"),
    ({"header": lambda h: h.__setitem__(0, "ros2")}, "its MCAP header (profile 'ros2'"),
    ({"messages": lambda m: next(x for x in m if x[0] == "/tf").__setitem__(4, 7)}, "its '/tf' messages"),
    ({"messages": lambda m: m[5].__setitem__(4, 1)}, "messages"),
    ({"attachments": lambda a: a[0].__setitem__(3, 1_700_000_000 * 10**9)}, "attachment 'scenario.yaml' differs"),
    ({"attachments": lambda a: a[1].__setitem__(4, 1)}, "attachment 'model.xml' differs"),
    ({"attachments": lambda a: a[2].__setitem__(1, "text/plain")}, "attachment 'model.mjb' differs"),
    ({"channels": lambda c: c[0].__setitem__(3, {"source": "a real flight"})}, "channel '/planquad/step' differs"),
    ({"attachments": lambda a: a.insert(0, a.pop(1))}, "not in the order"),
])
def test_the_header_sequences_attachment_times_and_channel_metadata_are_proved(genuine, tmp_path, capsys,
                                                                             change, message):
    changed = _edit(records(genuine.read_bytes()), **change)
    code, _, err = _verify(_write(tmp_path, "changed.mcap", rebuilt(changed)), capsys)
    assert code == 1 and "not reproduced" in err and message in err, err


def _dressed(log: Records, version: str) -> Records:
    """A log as planquad `version` wrote it, the best a forger can do: its metadata, header and
    summary in that release's shape."""
    import orjson

    from planquad.experiments.replay import summary_as_written_by

    def summary(messages):
        for message in messages:
            if message[0] == "/planquad/summary":
                message[3] = orjson.dumps(summary_as_written_by(orjson.loads(message[3]), version))

    return _edit(log, metadata=lambda m: m[0][1].__setitem__("planquad", version),
                 header=lambda h: h.__setitem__(1, f"planquad {version}"), messages=summary)


def test_a_protobuf_log_dressed_as_a_release_before_0_7_0_is_not_what_that_release_wrote(genuine, tmp_path,
                                                                                         capsys):
    """Every release before 0.7.0 wrote JSON steps: a protobuf log that claims one is held to JSON."""
    dressed = _dressed(records(genuine.read_bytes()), "0.6.0")
    code, _, err = _verify(_write(tmp_path, "dressed.mcap", rebuilt(dressed)), capsys)
    assert code == 1 and "its channel '/planquad/step' differs" in err and "written by planquad 0.6.0" in err, err


def _rewrite_controller(messages):
    import orjson

    for message in messages:
        if message[0] == "/planquad/summary":
            value = orjson.loads(message[3])
            value["controller"] = {"feedforward": "inversion", "gain": "finite_horizon"}
            message[3] = orjson.dumps(value)


DOWNGRADE_FORGERIES = {
    "a forged /tf track": ({"messages": lambda m: [x.__setitem__(3, m[-2][3]) for x in m if x[0] == "/tf"]},
                           "its '/tf' messages"),
    "a fake channel": ({"channels": lambda c: c.append(["/planquad/fake", "json", c[0][2], {}]),
                        "messages": lambda m: m.append(["/planquad/fake", 0, 0, b"{}", 0])},
                       "a channel planquad does not write: '/planquad/fake'"),
    "an extra attachment": ({"attachments": lambda a: a.append(["notes.txt", "text/plain", b"fine", 0, 0])},
                            "an attachment planquad does not write: 'notes.txt'"),
    "a rewritten summary.controller": ({"messages": _rewrite_controller}, "summary.controller"),
}


@pytest.mark.parametrize("version", ["0.1.0", "0.2.0"])
def test_a_log_naming_an_older_release_is_held_to_what_that_release_wrote(weighted, tmp_path, capsys, version):
    log = records(weighted.read_bytes())
    # Only the metadata's version changed: the header and the summary still say this release.
    code, _, err = _verify(_write(tmp_path, "claimed.mcap", rebuilt(_edit(
        log, metadata=lambda m: m[0][1].__setitem__("planquad", version)))), capsys)
    assert code == 1 and "not reproduced" in err and f"written by planquad {version}" in err
    # Dressed as that release wrote it (a run whose weights mean the same in every release): held
    # to every record, and said so.
    dressed = _dressed(log, version)
    code, out, err = _verify(_write(tmp_path, "dressed.mcap", rebuilt(dressed)), capsys)
    assert code == 0 and f"every other record equal to the log this run writes as planquad {version} " \
                         f"wrote it" in out, err
    for forgery, (change, message) in DOWNGRADE_FORGERIES.items():
        code, _, err = _verify(_write(tmp_path, "forged.mcap", rebuilt(_edit(dressed, **change))), capsys)
        assert code == 1 and message in err, (forgery, err)


RELEASE_LOGS = REPO / "tests" / "data" / "releases"


@pytest.mark.skipif(__import__("mujoco").__version__ != "4.1.0",
                    reason="written with MuJoCo 4.1.0, whose MJB another MuJoCo does not compile")
@pytest.mark.parametrize("name, version", [("v010_step_disturbed", "0.1.0"), ("v020_case_b", "0.2.0"),
                                           ("v030_case_b_adaptive", "0.3.0")])
def test_logs_of_earlier_releases_verify_record_for_record(tmp_path, capsys, name, version):
    """Logs written by the last commit of 0.1.0, 0.2.0 and 0.3.0 (tests/data/releases/README.md):
    every record is what that release wrote, and a forgery of any is found."""
    path = RELEASE_LOGS / f"{name}.mcap"
    code, out, err = _verify(path, capsys)
    assert code == 0 and "all 250 logged steps reproduced bit for bit" in out and \
        f"as planquad {version} wrote it" in out, err
    log = records(path.read_bytes())
    for forgery, (change, message) in DOWNGRADE_FORGERIES.items():
        code, _, err = _verify(_write(tmp_path, "forged.mcap", rebuilt(_edit(log, **change))), capsys)
        assert code == 1 and message in err, (forgery, err)


NEW_IN_060 = {
    "aerodynamics": "aerodynamics: {preset: half_kg}\n",
    "wind": "aerodynamics: {preset: half_kg}\nwind: {mean: [1.0, 0.0]}\n",
    "plant.actuator.model": "plant: {actuator: {model: motor, time_constant: 0.05, thrust_coefficient: 1.0e-6}}\n",
    "controller.feedforward": "aerodynamics: {preset: crazyflie}\ncontroller: {feedforward: drag_aware}\n",
    "controller.feedback": "controller: {feedback: mpc, rate: 100, Q: [1, 1, 1, 1, 1, 1], R: [1, 1]}\n",
    "trajectory.type": "trajectory: {type: retimed, reference: {type: circle}, duration: 1.0, rates: [0.5]}\n",
}


@pytest.mark.parametrize("field", sorted(NEW_IN_060))
def test_a_scenario_of_a_log_naming_0_5_0_cannot_hold_what_came_with_0_6_0(field):
    import planquad
    from planquad.errors import ScenarioError
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    text = "duration: 1.0\n" + NEW_IN_060[field]
    planquad.parse_scenario(text)                       # this release's
    with pytest.raises(ScenarioError, match=f"{field}: .*came with 0.6.0"):
        parse_scenario(text, source="log.mcap:scenario.yaml", defaults=default_vehicle(), writer="0.5.0")


def test_a_060_log_with_motors_dressed_as_050_is_refused(tmp_path, capsys):
    """Relabelled 0.5.0 (metadata, header, summary in 0.5.0's shape) a motors log verified 'as planquad
    0.5.0 wrote it', though 0.5.0 had no motors and no /planquad/motor topic."""
    text = SCENARIO.replace("actuator: {time_constant: 0.001, gain: 0.995}",
                            "actuator: {model: motor, time_constant: 0.02, thrust_coefficient: 1.0e-4}")
    text = text.replace("duration: 1.0", "duration: 0.2")
    genuine = logged_run(tmp_path, "motors", text)
    code, _, err = _verify(genuine, capsys)
    assert code == 0, err
    code, _, err = _verify(_write(tmp_path, "dressed.mcap", rebuilt(_dressed(records(genuine.read_bytes()),
                                                                               "0.5.0"))), capsys)
    assert code == 2 and "came with 0.6.0" in err, err


def test_a_cut_log_that_holds_steps_but_not_its_scene_is_refused(genuine, tmp_path, capsys):
    """A killed run's file is a prefix of the run's: /scene goes out when the file is opened, in the
    first chunk before any step, so a cut log with steps and no /scene is an edit. Each topic was
    held only to be a prefix of its own messages, and 0 messages is one: it verified."""
    data = genuine.read_bytes()
    cut = _write(tmp_path, "cut.mcap", data[:len(data) * 2 // 3])
    code, out, err = _verify(cut, capsys)
    assert code == 0 and "no summary (cut short)" in out and len(read_log(cut).steps) > 0, err
    without = _edit(records(data), messages=lambda messages: messages.__setitem__(
        slice(None), [m for m in messages if m[0] != "/scene"]))
    rebuilt_data = rebuilt(without, chunk_size=128 * 1024)
    forged = _write(tmp_path, "cut_no_scene.mcap", rebuilt_data[:len(rebuilt_data) * 2 // 3])
    assert len(read_log(forged).steps) > 0 and read_log(forged).summary is None
    code, _, err = _verify(forged, capsys)
    assert code == 1 and "'/scene' messages (0)" in err
