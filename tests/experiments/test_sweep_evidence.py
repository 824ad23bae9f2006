"""A sweep's checkpoint and tables are evidence: forged or malformed checkpoints refused in one
line (exit 2), changed inputs named, tables re-simulated bit for bit by `sweep --verify`, and
no output ever written through a link planted at a temporary name."""

import io
import json
import os
import pathlib
import re
import shutil
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planquad.cli.app import main
from planquad.errors import CheckpointError, OutputError
from planquad.experiments.sweep import run_sweep
from planquad.experiments.sweep_evidence import load_checkpoint
from planquad.experiments.sweep_outputs import CHECKPOINT, write_checkpoint, write_tables
from planquad.scenario.loader import load_resolved

FUZZ_EXAMPLES = int(os.environ.get("PLANQUAD_FUZZ_EXAMPLES", "40"))
WAYPOINTS = "t,X,Z\n0,0,0\n1.5,0.05,0.05\n3,0.1,0\n"
# 6 samples of 3 s (3000 steps: blocks at steps 0 and 2000) in shards of 3.
SCENARIO = ("duration: 3.0\ntrajectory: {type: csv, file: waypoints.csv}\nplant: {mass: 0.5}\n"
            "controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n"
            "sweep: {samples: 6, seed: 4, vary: {plant.mass: {uniform: [0.4, 0.6]}}}\n")
SHARD = ["--shard-size", "3"]


def sweep(capsys, *args):
    """`planquad sweep ARGS` in this process: (exit code, stdout, stderr)."""
    code = main(["sweep", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str) -> str:
    """The one line of an error (a progress bar aside)."""
    lines = [line for line in re.split(r"[\r\n]", err) if line.strip() and not line.startswith("verify:")]
    assert len(lines) == 1 and lines[0].startswith("planquad: error: ") and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """An interrupted sweep's folder (shard 0 finished, shard 3 stopped at step 2000) and the
    uninterrupted sweep's table."""
    here = tmp_path_factory.mktemp("evidence")
    (here / "waypoints.csv").write_text(WAYPOINTS)
    (here / "s.yaml").write_text(SCENARIO)
    scenario = load_resolved(here / "s.yaml")
    polls = {"n": 0}

    def stop():      # run_sweep polls before each shard, the loop before each block
        polls["n"] += 1
        return polls["n"] > 5

    cut = run_sweep(scenario, scenario.sweep, shard_size=3, stop=stop)
    assert list(cut.checkpoint.finished) == [0] and int(cut.checkpoint.interrupted[3].checkpoint["start"]) == 2000
    write_tables(cut, scenario.sweep, here / "cut")
    write_checkpoint(cut.checkpoint, here / "cut")
    assert main(["sweep", str(here / "s.yaml"), "-o", str(here / "whole"), *SHARD]) == 0
    return here


@pytest.fixture
def folder(made, tmp_path):
    """A copy of the made folders to forge in."""
    shutil.copytree(made, tmp_path, dirs_exist_ok=True)
    return tmp_path


def arrays_of(path: pathlib.Path) -> dict:
    with np.load(path) as data:
        return {name: data[name] for name in data.files}


def resaved(path: pathlib.Path, arrays: dict) -> None:
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def edited(change):
    def forge(path):
        arrays = arrays_of(path)
        change(arrays)
        resaved(path, arrays)
    return forge


def meta_edited(change):
    def forge(arrays):
        meta = json.loads(str(arrays["meta"]))
        change(meta)
        arrays["meta"] = np.array(json.dumps(meta))
    return edited(forge)


def member_replaced(name: str, data, compress=zipfile.ZIP_STORED):
    """The zip with member `name` (.npy) replaced by `data` (bytes, or a function writing them
    to the member), compressed as given."""
    def forge(path):
        with zipfile.ZipFile(path) as z:
            members = {m: z.read(m) for m in z.namelist() if m != name}
        with zipfile.ZipFile(path, "w") as z:
            for m, content in members.items():
                z.writestr(m, content)
            info = zipfile.ZipInfo(name)
            info.compress_type = compress
            with z.open(info, "w", force_zip64=True) as f:      # streamed: no big buffer here
                data(f) if callable(data) else f.write(data)
    return forge


def npy_bytes(array, *, allow_pickle=False) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=allow_pickle)
    return buffer.getvalue()


def npy_header(f, n: int) -> None:
    np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False, "shape": (n,)})


def zeros_bomb(f):
    """A .npy of 256 MiB of float zeros (it deflates to about 250 KB)."""
    npy_header(f, 32 << 20)
    chunk = bytes(4 << 20)
    for _ in range(64):
        f.write(chunk)


def huge_header(f):
    """A stored .npy whose header claims a billion floats, holding three."""
    npy_header(f, 10**9)
    f.write(bytes(24))


def all_rows(value):
    def change(arrays):
        for key in [k for k in arrays if k.startswith("rows.0.rms_") or k.startswith("rows.0.max_")]:
            arrays[key] = np.full(3, value)
    return change


FORGERIES = {
    "rows marked ok with RMS 1e-6": (edited(all_rows(1e-6)), "re-simulated gives"),
    "a start beyond the end": (edited(lambda a: a.update({"ck.3.start": np.array(10**6)})),
                               "ck.3.start: expected a step within the run (0 to 2999), got 1000000"),
    "NaN states": (edited(lambda a: a["ck.3.state"].__setitem__((1, 3), np.nan)),
                   "ck.3.state: expected finite numbers for the samples that did not diverge"),
    "a finite state nudged": (edited(lambda a: a.update({"ck.3.state": a["ck.3.state"] * (1 + 1e-12)})),
                              "differs from that sample re-simulated to step 2000"),
    "a wrong dtype": (edited(lambda a: a.update({"rows.0.steps": a["rows.0.steps"].astype(float)})),
                      "rows.0.steps: dtype <f8, expected <i8"),
    "a wrong shape": (edited(lambda a: a.update({"rows.0.rms_X": np.zeros(4)})),
                      "rows.0.rms_X: shape (4,), expected (3,)"),
    "a status neither ok nor diverged": (edited(lambda a: a.update({"rows.0.status": np.array(["ok", "ok", "good"])})),
                                         "rows.0.status[2] (sample 2) = 'good': expected ok or diverged"),
    "a zip bomb member": (member_replaced("rows.0.rms_X.npy", zeros_bomb, zipfile.ZIP_DEFLATED),
                          "its members claim more bytes than the file holds"),
    "a deflated member": (member_replaced("rows.0.rms_X.npy", npy_bytes(np.zeros(3)), zipfile.ZIP_DEFLATED),
                          "member 'rows.0.rms_X.npy' is compressed or encrypted"),
    "a header claiming a billion floats": (member_replaced("rows.0.rms_X.npy", huge_header),
                                           "rows.0.rms_X: shape (1000000000,), expected (3,)"),
    "a pickle": (member_replaced("rows.0.reason.npy", npy_bytes(np.array(["", "", ""], dtype=object),
                                                                 allow_pickle=True)),
                 "rows.0.reason: holds Python objects (a pickle)"),
    "a truncated zip": (lambda p: p.write_bytes(p.read_bytes()[:len(p.read_bytes()) // 2]),
                        "not a checkpoint planquad wrote"),
    "a non-zip file": (lambda p: p.write_text("duration: 3.0\n"), "not a checkpoint planquad wrote"),
    "a missing array": (edited(lambda a: a.pop("rows.0.status")), "array rows.0.status is missing"),
    "an extra array": (edited(lambda a: a.update({"evil": np.zeros(3)})),
                       "array 'evil' is not one a checkpoint of this sweep has"),
    "a meta that is no JSON": (edited(lambda a: a.update({"meta": np.array("{not json")})), "meta: not JSON"),
    "a finished shard the sweep has not": (meta_edited(lambda m: m.update({"finished": [0, 7]})),
                                           "meta: finished: expected shard starts of this sweep"),
    "a meta without its inputs": (meta_edited(lambda m: m.pop("inputs")),
                                  "meta: expected the keys fingerprint, inputs, finished, interrupted"),
    "a link to another file": (lambda p: (p.unlink(), p.symlink_to(p.parent / "results.csv")),
                               "cannot be read"),
}


@pytest.mark.parametrize("name", FORGERIES)
def test_forged_and_malformed_checkpoints_are_refused_in_one_line(folder, capsys, name):
    forge, message = FORGERIES[name]
    checkpoint = folder / "cut" / CHECKPOINT
    forge(checkpoint)
    before = (folder / "cut" / "results.csv").read_bytes()
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "cut", *SHARD, "--resume")
    line = one_line(err)
    assert code == 2 and str(checkpoint) in line and message in line, line
    assert (folder / "cut" / "results.csv").read_bytes() == before          # nothing written


def test_a_checkpoint_of_another_scenario_or_shard_size_is_refused(folder, capsys):
    (folder / "s.yaml").write_text(SCENARIO.replace("mass: 0.5}", "mass: 0.55}"))
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "cut", *SHARD, "--resume")
    assert code == 2 and "the scenario" in one_line(err) and "changed (SHA-256" in err
    (folder / "s.yaml").write_text(SCENARIO)
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "cut", "--shard-size", "2", "--resume")
    assert code == 2 and "the checkpoint is of another sweep" in one_line(err)


def test_a_csv_changed_between_interrupt_and_resume_is_refused_naming_it(folder, capsys):
    (folder / "waypoints.csv").write_text(WAYPOINTS.replace("0.05,0.05", "0.06,0.05"))
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "cut", *SHARD, "--resume")
    line = one_line(err)
    assert code == 2 and f"trajectory.file {folder / 'waypoints.csv'} changed" in line, line


def test_a_genuine_checkpoint_is_spot_checked_and_resumes_to_the_uninterrupted_table(folder, capsys):
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "cut", *SHARD, "--resume")
    assert code == 0, err
    assert "re-simulated rows 0, 1, 2 and sample" in err and "to step 2000 (in flight) bit for bit" in err
    assert (folder / "cut" / "results.csv").read_bytes() == (folder / "whole" / "results.csv").read_bytes()
    assert not (folder / "cut" / CHECKPOINT).exists()


def test_the_spot_checked_rows_are_drawn_at_random(made):
    scenario = load_resolved(made / "s.yaml")
    said = {load_checkpoint(made / "cut", scenario, scenario.sweep, shard_size=3, spot_rows=1,
                            rng=np.random.default_rng(seed))[1].split(" and ")[0] for seed in range(8)}
    assert len(said) > 1, said


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 255)), min_size=1, max_size=8),
       st.integers(0, 1 << 20))
def test_mutated_checkpoints_load_or_are_refused_never_crash(made, tmp_path_factory, flips, cut):
    folder = tmp_path_factory.mktemp("fuzz")
    data = bytearray((made / "cut" / CHECKPOINT).read_bytes())
    for at, value in flips:
        data[at % len(data)] = value
    (folder / CHECKPOINT).write_bytes(bytes(data[:max(1, len(data) - cut % 64)]))
    scenario = load_resolved(made / "s.yaml")
    try:
        load_checkpoint(folder, scenario, scenario.sweep, shard_size=3, spot_rows=1)
    except (CheckpointError, OutputError) as error:
        assert str(error).startswith(str(folder / CHECKPOINT)) and "\n" not in str(error)


@settings(max_examples=max(FUZZ_EXAMPLES // 2, 5), deadline=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_checkpoints_with_changed_values_load_or_are_refused_never_crash(made, tmp_path_factory, data):
    """Any one value of any array changed (NaN, inf, huge, negative, another string): refused
    in one CheckpointError, or loaded when the spot checks agree with it."""
    folder = tmp_path_factory.mktemp("values")
    arrays = arrays_of(made / "cut" / CHECKPOINT)
    name = data.draw(st.sampled_from(sorted(k for k in arrays if k != "meta" and arrays[k].size)))
    array = arrays[name].copy()
    at = data.draw(st.integers(0, array.size - 1))
    if array.dtype.kind == "U":
        value = data.draw(st.sampled_from(["", "ok", "diverged", "interrupted", "x" * 40]))
    elif array.dtype.kind == "b":
        value = data.draw(st.booleans())
    elif array.dtype.kind in "iu":
        value = data.draw(st.integers(np.iinfo(array.dtype).min, np.iinfo(array.dtype).max))
    else:
        value = data.draw(st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, -1.0, 1e-6]))
    array.reshape(-1)[at] = value
    arrays[name] = array
    resaved(folder / CHECKPOINT, arrays)
    scenario = load_resolved(made / "s.yaml")
    try:
        load_checkpoint(folder, scenario, scenario.sweep, shard_size=3, spot_rows=3)
    except CheckpointError as error:
        assert str(error).startswith(str(folder / CHECKPOINT)) and "\n" not in str(error)


# --- sweep --verify


def test_verify_certifies_a_genuine_table(made, capsys):
    code, out, _ = sweep(capsys, made / "s.yaml", "-o", made / "whole", "--verify")
    assert code == 0 and out.strip().splitlines()[-1] == ("verified: 6 of 6 rows re-simulated bit for bit "
                                                          "(results.csv, results.parquet); summary.json "
                                                          "agrees with the table")


def test_verify_of_random_rows_prints_its_seed_and_the_same_seed_chooses_the_same_rows(made, capsys):
    code, out, _ = sweep(capsys, made / "s.yaml", "-o", made / "whole", "--verify", "--verify-rows", "2")
    first = out.splitlines()[0]
    assert code == 0 and first.startswith("rows chosen at random with --verify-seed ") and " 2 of 6: " in first
    seed = first.split("--verify-seed ")[1].split(":")[0]
    code, again, _ = sweep(capsys, made / "s.yaml", "-o", made / "whole", "--verify", "--verify-rows", "2",
                           "--verify-seed", seed)
    assert code == 0 and again.splitlines()[0] == first
    assert again.strip().splitlines()[-1].startswith("verified: 2 of 6 rows re-simulated bit for bit")


def test_verify_names_the_first_forged_row_and_column_of_the_csv(folder, capsys):
    path = folder / "whole" / "results.csv"
    lines = path.read_text().splitlines()
    column = lines[0].split(",").index("rms_position_error")
    true = {}
    for row in (4, 5):                  # row k is line k + 1
        cells = lines[row + 1].split(",")
        true[row], cells[column] = cells[column], "1e-06"
        lines[row + 1] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "whole", "--verify")
    assert code == 1 and one_line(err).endswith(f"results.csv: row 4, column rms_position_error: the table has "
                                                f"'1e-06', re-simulation gives {true[4]}")


def test_verify_names_a_forged_row_of_the_parquet_file(folder, capsys):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = folder / "whole" / "results.parquet"
    table = pq.read_table(path)
    status = table.column("status").to_pylist()
    status[2] = "diverged"
    table = table.set_column(table.column_names.index("status"), "status", pa.array(status))
    pq.write_table(table, path)
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "whole", "--verify")
    assert code == 1 and "results.parquet: row 2, column status: the table has 'diverged', re-simulation " \
                         "gives 'ok'" in one_line(err)


def test_verify_checks_the_summary_against_the_table(folder, capsys):
    path = folder / "whole" / "summary.json"
    summary = json.loads(path.read_text())
    summary["success_rate"] = 0.5
    path.write_text(json.dumps(summary))
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "whole", "--verify")
    assert code == 1 and "summary.json: success_rate is 0.5, the table gives 1.0" in one_line(err)


def test_verify_says_which_input_changed_since_the_table(folder, capsys):
    (folder / "waypoints.csv").write_text(WAYPOINTS.replace("0.05,0.05", "0.06,0.05"))
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "whole", "--verify")
    assert code == 1 and f"trajectory.file {folder / 'waypoints.csv'} is not the one the table was made from" \
        in one_line(err)


def test_verify_counts_the_rows_an_interrupted_sweep_did_not_fly(made, capsys):
    code, out, err = sweep(capsys, made / "s.yaml", "-o", made / "cut", "--verify")
    assert code == 0, err
    assert out.strip().splitlines()[-1].startswith("verified: 3 of 6 rows re-simulated bit for bit "
                                                   "(results.csv, results.parquet); 3 rows not flown")


# --- temporary outputs


def test_no_output_is_written_through_a_link_planted_at_a_temporary_name(made, tmp_path, monkeypatch):
    """Links at the old predictable names (.NAME.PID.partial.SUFFIX) and at the first names the
    temporary folder would draw: every one left as it was, its target untouched."""
    import tempfile

    scenario = load_resolved(made / "s.yaml")
    result = run_sweep(scenario, scenario.sweep, shard_size=3, stop=lambda: False)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "out"
    out.mkdir()
    drawn = [f"guess{i}" for i in range(4)]
    planted = []
    for name in ("results.csv", "results.parquet", "summary.json", CHECKPOINT):
        stem, suffix = name.rsplit(".", 1)
        planted.append(out / f".{name}.{os.getpid()}.partial.{suffix}")
        planted += [out / f".{name}.{guess}.partial" for guess in drawn]
    for link in planted:
        link.symlink_to(victim)
    monkeypatch.setattr(tempfile, "_get_candidate_names", lambda: iter(drawn + [f"free{i}" for i in range(99)]))
    write_tables(result, scenario.sweep, out)
    cut = run_sweep(scenario, scenario.sweep, shard_size=3, stop=iter([False] * 5 + [True] * 99).__next__)
    write_checkpoint(cut.checkpoint, out)
    assert victim.read_text() == "precious\n"
    assert all(link.is_symlink() and link.resolve() == victim for link in planted)
    assert (out / "results.csv").read_bytes() == (made / "whole" / "results.csv").read_bytes()
    assert not (out / "results.csv").is_symlink() and (out / CHECKPOINT).is_file()
    umask = os.umask(0o22)
    os.umask(umask)
    assert (out / "results.csv").stat().st_mode & 0o777 == 0o666 & ~umask      # the usual mode, not 0600
    assert sorted(p.name for p in out.iterdir() if not p.is_symlink()) == \
        ["checkpoint.npz", "results.csv", "results.parquet", "summary.json"]      # no temporary left


@pytest.mark.parametrize("args, message", [
    (["--verify", "--resume"], "use it without --resume"),
    (["--verify", "--verify-rows", "0"], "--verify-rows 0: expected 1 or more"),
    (["--verify", "--verify-seed", "3"], "--verify-seed chooses the rows of --verify-rows N"),
    (["--verify-rows", "2"], "--verify-rows and --verify-seed go with --verify"),
    # numpy's "ValueError: expected non-negative integer", a traceback
    (["--verify", "--verify-rows", "1", "--verify-seed", "-1"], "--verify-seed -1: expected a whole number >= 0"),
])
def test_bad_verify_requests_are_refused_in_one_line(made, capsys, args, message):
    code, _, err = sweep(capsys, made / "s.yaml", "-o", made / "whole", *args)
    assert code == 2 and message in one_line(err)


def test_verify_without_a_table_or_with_a_table_that_is_none_is_refused(folder, capsys):
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder, "--verify")
    assert code == 2 and "no results.csv or results.parquet to verify" in one_line(err)
    (folder / "whole" / "results.parquet").write_bytes(b"PAR1 not really")
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "whole", "--verify")
    assert code == 2 and "results.parquet: not a sweep table" in one_line(err)


def test_an_exported_sample_is_never_written_through_a_link(made, tmp_path, capsys):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    (tmp_path / "sample-2.yaml").symlink_to(victim)          # dangling or not: never followed
    code, _, err = sweep(capsys, made / "s.yaml", "-o", tmp_path, "--export-sample", 2, "--force")
    assert code == 2 and "is a symbolic link" in one_line(err) and victim.read_text() == "precious\n"


def test_verify_redraws_the_samples_and_seed_the_summary_records(folder, capsys):
    """A Monte Carlo swept with --samples/--seed verifies without them repeated (they come from
    its summary.json); given anew they override it, and other draws differ from the table."""
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "few", "--samples", "2", "--seed", "7")
    assert code == 0, err
    code, out, err = sweep(capsys, folder / "s.yaml", "-o", folder / "few", "--verify")
    assert code == 0 and out.strip().splitlines()[-1].startswith("verified: 2 of 2 rows"), err
    code, _, err = sweep(capsys, folder / "s.yaml", "-o", folder / "few", "--verify", "--seed", "8")
    assert code == 1 and "row 0, column plant.mass: the table has" in one_line(err)
