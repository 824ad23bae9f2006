"""Hostile scenario files and damaged logs: refused with a message, never a traceback (issue 8)."""

import os

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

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
    "huge number": (b"duration: 1.0e308\n", "expected at most 1000000000 steps"),
    "too many steps": (b"duration: 1.0e6\ntimestep: 1.0e-6\n", "expected at most 1000000000 steps"),
}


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
        "controller": {"feedback": "lqr", "Q": [10] * 6, "R": [1, 1]},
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
    ("/etc/passwd", None, "expected an MJCF model file (.xml)"),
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
