"""The files a scenario names (a CSV trajectory, a retimed reference's CSV, a wind series, a
model_file) lie in its own folder or below unless the user allows another (--allow-files DIR,
allow_files=); a log's scenario reads only what the log carries, whatever the user allowed."""

import pathlib

import pytest

from conftest import logged_run, planquad, verify_here
from planquad.cli import main
from planquad.errors import ScenarioError

WAYPOINTS = "t,X,Z\n0,0,0\n5,1,0.5\n"
FIELDS = [
    ("trajectory: {type: csv, file: FILE, hold_end: true}", "trajectory.file"),
    ("trajectory: {type: retimed, duration: 1.0, rates: [1.0], reference: {type: csv, file: FILE, hold_end: true}}",
     "trajectory.reference.file"),
    ("aerodynamics: {preset: half_kg}\nwind: {series: {file: FILE}}", "wind.series.file"),
    ("model_file: FILE", "model_file"),
]


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err.strip()


@pytest.mark.parametrize("block, field", FIELDS)
@pytest.mark.parametrize("named", ["/etc/passwd", "../outside.csv", "link.csv"])
def test_a_scenario_naming_a_file_outside_its_folder_is_refused_naming_the_field(tmp_path, capsys, block, field,
                                                                                  named):
    (tmp_path / "outside.csv").write_text("root:x:0:0:secret\n")
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "link.csv").symlink_to(tmp_path / "outside.csv")     # a link inside pointing out
    (folder / "s.yaml").write_text(f"duration: 1.0\n{block.replace('FILE', named)}\n")
    assert main(["check", str(folder / "s.yaml")]) == 2
    line = _one_line(capsys)
    assert f"{field}: {named} lies outside the scenario's folder" in line and "--allow-files" in line
    assert "root:" not in line and "secret" not in line


def test_allow_files_lets_the_user_name_another_folder(tmp_path, capsys):
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "w.csv").write_text(WAYPOINTS)
    (tmp_path / "s").mkdir()
    scenario = tmp_path / "s" / "s.yaml"
    scenario.write_text("duration: 1.0\ntrajectory: {type: csv, file: ../shared/w.csv, hold_end: true}\n")
    assert main(["check", str(scenario)]) == 2
    capsys.readouterr()
    assert main(["check", str(scenario), "--allow-files", str(tmp_path / "shared")]) == 0
    import planquad

    with pytest.raises(ScenarioError, match="lies outside"):
        planquad.load_scenario(scenario)
    assert planquad.load_scenario(scenario, allow_files=[tmp_path / "shared"]).trajectory.t_end == 5.0
    with pytest.raises(ScenarioError, match="lies outside"):
        planquad.parse_scenario("duration: 1.0\ntrajectory: {type: csv, file: /etc/passwd}\n")


def test_a_csv_that_is_not_ours_is_shown_only_as_a_bounded_snippet(tmp_path, capsys):
    (tmp_path / "x.csv").write_text("root:x:0:0:root:/root:/bin/bash\x1b[2J" + "A" * 5000 + "\n")
    (tmp_path / "s.yaml").write_text("duration: 1.0\ntrajectory: {type: csv, file: x.csv}\n")
    assert main(["check", str(tmp_path / "s.yaml")]) == 2
    line = _one_line(capsys)
    assert "/bin/bash" not in line and "\x1b" not in line and "AAAA" not in line and len(line) < 200
    (tmp_path / "w.csv").write_text("t,w_X,w_Z\n0," + "9" * 5000 + "x,0\n")
    (tmp_path / "w.yaml").write_text("duration: 1.0\naerodynamics: {preset: half_kg}\nwind: {series: {file: w.csv}}\n")
    assert main(["check", str(tmp_path / "w.yaml")]) == 2
    assert len(_one_line(capsys)) < 300


def test_an_exported_sample_carries_its_files_and_runs_from_anywhere(tmp_path):
    (tmp_path / "wp.csv").write_text(WAYPOINTS)
    (tmp_path / "s.yaml").write_text("duration: 0.5\ntrajectory: {type: csv, file: wp.csv, hold_end: true}\n"
                                     "sweep: {samples: 3, seed: 0, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n")
    result = planquad("sweep", tmp_path / "s.yaml", "-o", tmp_path / "out", "--export-sample", "1")
    assert result.returncode == 0, result.stderr
    text = (tmp_path / "out" / "sample-1.yaml").read_text()
    assert "file: sample-1-files/wp.csv" in text and str(tmp_path) not in text.split("\n", 1)[1]
    assert (tmp_path / "out" / "sample-1-files" / "wp.csv").read_text() == WAYPOINTS
    (tmp_path / "wp.csv").unlink()           # the export stands alone
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    result = planquad("run", tmp_path / "out" / "sample-1.yaml", "--log", "x.mcap", cwd=elsewhere)
    assert result.returncode == 0, result.stderr


def test_a_logs_retimed_reference_reads_no_file_outside_it_whatever_the_user_allowed(tmp_path, capsys):
    from test_trust import forge

    genuine = logged_run(tmp_path, "g", "name: g\nduration: 0.2\n")
    hostile = ("name: g\nduration: 0.2\ntrajectory: {type: retimed, duration: 1.0, rates: [1.0], "
               "reference: {type: csv, file: /etc/passwd}}\n")
    log = forge(genuine, tmp_path / "h.mcap", hostile)
    code, out, err = verify_here(log, capsys)
    assert code == 2 and "trajectory.reference.file" in err and "does not carry" in err and "root:" not in err + out
    assert main(["replay", str(log), "--verify", "--allow-files", "/etc"]) == 2
    assert "root:" not in capsys.readouterr().err
    assert pathlib.Path("/etc/passwd").exists()


def test_a_retimed_scenario_written_elsewhere_carries_the_files_it_names(tmp_path, capsys):
    """check --retime -o OTHER/r.yaml named ../s/w.csv, which the confinement refuses: the file is
    copied to OTHER/r-files/ and named there."""
    (tmp_path / "s").mkdir()
    (tmp_path / "out").mkdir()
    (tmp_path / "s" / "w.csv").write_text("t,X,Z\n0,0,0\n1,3,0\n2,0,0\n")
    (tmp_path / "s" / "s.yaml").write_text("duration: 2.0\ntrajectory: {type: csv, file: w.csv}\n"
                                           "plant: {actuator: {time_constant: 0.01, gain: 1.0, thrust_max: 2.0}}\n")
    out = tmp_path / "out" / "r.yaml"
    assert main(["check", str(tmp_path / "s" / "s.yaml"), "--retime", "-o", str(out)]) == 0
    assert "file: r-files/w.csv" in out.read_text() and ".." not in out.read_text()
    assert (tmp_path / "out" / "r-files" / "w.csv").read_text() == (tmp_path / "s" / "w.csv").read_text()
    capsys.readouterr()
    assert main(["check", str(out)]) == 0
