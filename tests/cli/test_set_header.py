"""The comment line planquad puts atop a scenario's text (the file's name, the --set settings) is
one line whatever they hold: a newline in a --set value or a file name put YAML of its own into
the text, so `run --set 'description="a<newline>plant: {mass: 9}<newline>#"'` was refused as a
scenario "changed with dataclasses.replace" (its text no longer described it)."""

from planquad.cli.app import main
from planquad.logs.reader import read_log


def test_a_newline_in_a_setting_or_a_file_name_stays_in_the_comment(tmp_path, capsys):
    waypoints = tmp_path / "w.csv"
    waypoints.write_text("t,X,Z\n0,0,0\n10,0.01,0\n")
    scenario = tmp_path / "a\nplant: {mass: 9}\n#.yaml"       # the file's own name, in the carried text
    scenario.write_text(f"name: s\nduration: 0.1\ntrajectory: {{type: csv, file: {waypoints.name}}}\n")
    for settings, log in (([], tmp_path / "a.mcap"),
                          (["--set", 'description="a\nplant: {mass: 9}\n#"'], tmp_path / "b.mcap")):
        code = main(["run", str(scenario), "--log", str(log), *settings])
        assert code == 0, capsys.readouterr().err
        text = read_log(log).attachments["scenario.yaml"].decode()
        assert text.startswith("# ") and "\nplant" not in text
        assert main(["replay", str(log), "--verify"]) == 0


def test_an_exported_sample_and_a_retimed_scenario_keep_the_file_name_in_their_comment(tmp_path, capsys):
    import shutil

    from conftest import REPO

    swept = tmp_path / "b\nplant: {mass: 9}\n#.yaml"
    swept.write_text("name: s\nduration: 0.1\ntrajectory: {type: circle}\n"
                     "sweep: {samples: 2, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n")
    assert main(["sweep", str(swept), "-o", str(tmp_path / "ex"), "--export-sample", "0"]) == 0
    unflyable = tmp_path / "c\nplant: {mass: 9}\n#.yaml"
    shutil.copy(REPO / "scenarios/unflyable.yaml", unflyable)
    assert main(["check", str(unflyable), "--retime", "-o", str(tmp_path / "rt.yaml")]) == 0
    for written in (tmp_path / "ex" / "sample-0.yaml", tmp_path / "rt.yaml"):
        assert "\nplant: {mass: 9}" not in written.read_text()


def test_a_scenarios_own_log_outside_the_folder_you_run_from_is_refused(tmp_path, capsys, monkeypatch):
    # `log: /path/victim` (no .mcap) was overwritten with an MCAP under --force; `log: ../x.mcap` written
    victim = tmp_path / "victim"
    victim.write_text("precious\n")
    monkeypatch.chdir(tmp_path)
    for log in (str(victim), "../x.mcap", "logs/x.txt"):
        (tmp_path / "s.yaml").write_text(f"name: s\nduration: 0.05\ntrajectory: {{type: circle}}\nlog: {log}\n")
        assert main(["run", str(tmp_path / "s.yaml"), "--force"]) == 2
        assert "the scenario's log is not a .mcap file under the folder you run from" in capsys.readouterr().err
    assert victim.read_text() == "precious\n" and not (tmp_path.parent / "x.mcap").exists()
    # the user may still say where: --log, or --set log=
    assert main(["run", str(tmp_path / "s.yaml"), "--log", str(tmp_path / "a.mcap")]) == 0
    assert main(["run", str(tmp_path / "s.yaml"), "--set", f"log={tmp_path / 'b.mcap'}"]) == 0
