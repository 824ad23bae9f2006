"""`sweep --verify` holds summary.json to every field `planquad sweep` writes, not only the table's
figures.

It compared the table's figures and, where present, the scenario, fields, seed and grid: a
summary.json with a forged `lyapunov_margin` (a result: κ⁺ of the nominal design), an engine that
did not fly it, a field no sweep writes, or without its `seed` said "summary.json agrees with the
table".
"""

import json
import re

import pytest

from planquad.cli.app import main

SCENARIO = ("name: summary_fields\nduration: 0.3\nplant: {mass: 0.5}\n"
            "controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n"
            "sweep: {samples: 2, seed: 1, vary: {plant.mass: {uniform: [0.4, 0.6]}}}\n")


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    here = tmp_path_factory.mktemp("summary_fields")
    (here / "s.yaml").write_text(SCENARIO)
    assert main(["sweep", str(here / "s.yaml"), "-o", str(here / "out")]) == 0
    return here


def _verify(folder, capsys) -> tuple[int, str]:
    code = main(["sweep", str(folder / "s.yaml"), "-o", str(folder / "out"), "--verify"])
    out, err = capsys.readouterr()
    lines = [line for line in re.split(r"[\r\n]", err) if line.strip() and not line.startswith("verify:")]
    return code, (lines[-1] if lines else out.strip().splitlines()[-1])


def _edited(made, tmp_path, change):
    import shutil

    shutil.copytree(made, tmp_path, dirs_exist_ok=True)
    path = tmp_path / "out" / "summary.json"
    summary = json.loads(path.read_text())
    change(summary)
    path.write_text(json.dumps(summary, indent=2) + "\n")
    return tmp_path


def test_a_genuine_summary_verifies(made, capsys):
    code, line = _verify(made, capsys)
    assert code == 0 and "summary.json agrees with the table" in line, line


FORGERIES = {
    "a forged lyapunov_margin": (lambda s: s.update(lyapunov_margin={"kappa_plus_min": 0.9, "at": 0.1}),
                                 "summary.json: lyapunov_margin is"),
    "a field no sweep writes": (lambda s: s.update(certified="by the lab"),
                                "summary.json: certified is no field a sweep writes"),
    "the seed dropped": (lambda s: s.pop("seed"), "summary.json: seed is missing"),
    "another sampling": (lambda s: s.update(sampling="continuous"), "summary.json: sampling is continuous"),
    "an engine that is no name": (lambda s: s.update(engine={"gpu": True}), "summary.json: engine is"),
    "an input the scenario does not name": (lambda s: s["inputs"].update({"trajectory.file": {
        "path": "x.csv", "sha256": "0" * 64}}), "summary.json: inputs are not the scenario"),
}


@pytest.mark.parametrize("name", sorted(FORGERIES))
def test_a_summary_with_a_field_the_sweep_did_not_write_is_refused(made, tmp_path, capsys, name):
    change, message = FORGERIES[name]
    code, line = _verify(_edited(made, tmp_path, change), capsys)
    assert code == 1 and message in line, line
