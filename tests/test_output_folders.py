"""Output folders and files that cannot be made or written: one line and an exit code, never a
traceback, and for a folder, refused before any flight (sweep, sweep --export-sample, compare)."""

import errno
import subprocess
import sys
import textwrap

import pytest

from planquad.cli.app import main
from planquad.errors import WriteFailed
from planquad.files import written_atomically

SCENARIO = textwrap.dedent("""\
    name: folders
    duration: 0.05
    timestep: 0.001
    trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
    controller: {feedback: lqr}
    sweep: {samples: 2, vary: {plant.mass: {uniform: [0.9, 1.1]}}}
    """)


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    return path


@pytest.mark.parametrize("out", ["/dev/null/x", "afile/sub", "dangling"])
@pytest.mark.parametrize("command", [["sweep"], ["sweep", "--export-sample", "0"], ["compare", "--controllers", "paper"]])
def test_an_output_folder_that_cannot_be_made_is_one_line_exit_2(scenario, out, command, capsys):
    # NotADirectoryError / FileExistsError from mkdir were tracebacks (after the sweep had flown)
    target = out if out.startswith("/") else str(scenario.parent / out)
    code = main([command[0], str(scenario), *command[1:], "-o", target])
    err = capsys.readouterr().err
    assert code == 2 and "cannot make the output folder" in err and "Traceback" not in err
    assert not (scenario.parent / "nowhere").exists()


def test_an_output_that_cannot_be_written_to_the_end_is_writefailed_and_the_old_file_stays(tmp_path):
    target = tmp_path / "results.csv"
    target.write_text("old")
    with pytest.raises(WriteFailed, match="File too large"):
        with written_atomically(target) as partial:
            partial.write_text("new, half")
            raise OSError(errno.EFBIG, "File too large")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["results.csv"]


def test_a_sweep_under_a_file_size_limit_ends_in_one_line_exit_1(scenario):
    # pyarrow's OSError (errno 27) writing results.parquet was a traceback
    code = (f"import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (300, 300)); "
            f"from planquad.cli.app import main; sys.exit(main(['sweep', {str(scenario)!r}, '-o', "
            f"{str(scenario.parent / 'out')!r}]))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    assert "cannot write it" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("command, folder", [(["sweep", "--logs", "all"], "logs"),
                                             (["compare", "--controllers", "paper"], "figures")])
def test_a_link_planted_at_a_folder_planquad_names_is_refused_before_any_flight(scenario, command, folder, capsys):
    # DIR/logs -> elsewhere: `sweep --logs all` wrote sample-K.mcap there; DIR/figures: compare's PNGs
    out, elsewhere = scenario.parent / "out", scenario.parent / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / folder).symlink_to(elsewhere)
    code = main([command[0], str(scenario), *command[1:], "-o", str(out)])
    assert code == 2 and "is a symbolic link" in capsys.readouterr().err
    assert list(elsewhere.iterdir()) == [] and sorted(p.name for p in out.iterdir()) == [folder]
