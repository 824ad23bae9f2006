"""`planquad run`'s process ends without the interpreter's teardown (planquad.cli.app.console),
and still does what that shutdown would: atexit handlers, stdout flushed, other threads waited
for, the log complete, the exit code kept."""

import subprocess
import sys

from mcap.reader import make_reader

from conftest import REPO

SHORT = "name: short\nduration: 0.2\ntrajectory: {type: circle}\n"


def _command(tmp_path, before: str, *args: str) -> subprocess.CompletedProcess:
    """`planquad ARGS` through console(), as the script runs it, after the code `before`."""
    code = (f"import sys\n{before}\nsys.argv = ['planquad', *{list(args)!r}]\n"
            "from planquad.cli.app import console\nconsole()\n")
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)


def _steps(path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages(topics=["/planquad/step"]))


def test_atexit_handlers_run_and_stdout_is_flushed_after_them(tmp_path):
    (tmp_path / "s.yaml").write_text(SHORT)
    log = tmp_path / "s.mcap"
    result = _command(tmp_path, "import atexit; atexit.register(lambda: print('atexit ran'))",
                      "run", str(tmp_path / "s.yaml"), "--log", str(log))
    assert result.returncode == 0, result.stderr
    assert "planquad run: short" in result.stdout and result.stdout.rstrip().endswith("atexit ran")
    assert _steps(log) == 200


def test_another_thread_alive_gets_the_usual_shutdown(tmp_path):
    (tmp_path / "s.yaml").write_text(SHORT)
    done, log = tmp_path / "thread.txt", tmp_path / "s.mcap"
    # A thread that writes its file a second after the run's log appears (the run is done by then).
    start = (f"import threading, time, pathlib\n"
             f"def late():\n"
             f"    while not pathlib.Path({str(log)!r}).exists(): time.sleep(0.01)\n"
             f"    time.sleep(1.0); pathlib.Path({str(done)!r}).write_text('done')\n"
             f"threading.Thread(target=late).start()")
    result = _command(tmp_path, start, "run", str(tmp_path / "s.yaml"), "--log", str(log))
    assert result.returncode == 0, result.stderr
    assert done.read_text() == "done"      # the interpreter waited for it


def test_exit_codes_are_kept(tmp_path):
    (tmp_path / "bad.yaml").write_text("name: bad\nduration: -1\ntrajectory: {type: circle}\n")
    result = _command(tmp_path, "", "run", str(tmp_path / "bad.yaml"), "--log", str(tmp_path / "b.mcap"))
    assert result.returncode == 2 and "planquad: error:" in result.stderr
    assert _command(tmp_path, "", "run", "--help").returncode == 0        # argparse's own exit
