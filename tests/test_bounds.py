"""Bounded by construction (issue 22, item 6): what a file can cost is counted and refused before any
work; a signal ends every command with 128 + signum; no input in the list gives a traceback; text
from files reaches no terminal or matplotlib raw."""

import io
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import planquad
from conftest import REPO
from planquad.cli import main


def one_line_error(err: str, *words) -> None:
    """stderr is one `planquad:` line, no traceback, no raw escape, holding every word."""
    assert "Traceback" not in err and "\x1b" not in err, err
    assert err.startswith("planquad:") and len(err.strip().splitlines()) == 1, err
    for word in words:
        assert word in err, (word, err)


def run_refused(tmp_path, capsys, text: str, *words, command: str = "run") -> str:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    log = tmp_path / "s.mcap"
    argv = [command, str(path)] + (["--log", str(log)] if command == "run" else [])
    assert main(argv) == 2, capsys.readouterr().err
    err = capsys.readouterr().err
    one_line_error(err, *words)
    assert not log.exists()          # refused before any log was written
    return err


# --- cost limits: each counted from the fields, refused before anything is built

def _dryden(n: int, **fields) -> str:
    items = ", ".join("{type: dryden, seed: %d%s}" % (i, "".join(f", {k}: {v}" for k, v in fields.items()))
                      for i in range(n))
    return f"disturbances: [{items}]\n"


COSTLY = {
    # 2 KB, 40 Dryden filters: grew past 3 GB in 60 s
    "40 dryden": ("duration: 20000.0\ntimestep: 0.01\ntrajectory: {type: hover}\n" + _dryden(40, sample_time=0.0001),
                  ["disturbances: 40 disturbances, expected at most 32"]),
    # a few Dryden filters whose series would not fit: their memory, counted
    "dryden memory": ("duration: 20000.0\ntimestep: 0.01\ntrajectory: {type: hover}\n" + _dryden(2),
                      ["disturbances: the Dryden series hold 2e+07 grid points", "(320 MB), expected at most "
                       "10000000 (160 MB)", "raise their sample_time"]),
    "dryden long duration": ("duration: 1500.0\ntimestep: 0.01\ntrajectory: {type: hover}\n"
                             + _dryden(1, sample_time=0.0001), ["1.5e+07 grid points", "expected at most 10000000"]),
    # 15,000 rotor losses: ~10 min for 15 s simulated
    "15000 rotor losses": ("duration: 15.0\ndisturbances: ["
                           + ", ".join("{type: rotor_loss, rotor: 1, fraction: 0.0, at: %g}" % (k * 1e-3)
                                       for k in range(15_000)) + "]\n",
                           ["not valid YAML: more than 50000 values"]),    # counted while composing
    "40 rotor losses": ("duration: 15.0\ndisturbances: ["
                        + ", ".join("{type: rotor_loss, rotor: 1, fraction: 0.0, at: %d}" % k for k in range(40))
                        + "]\n", ["disturbances: 40 disturbances, expected at most 32"]),
    "20 rotor losses": ("duration: 15.0\ndisturbances: ["
                        + ", ".join("{type: rotor_loss, rotor: 1, fraction: 0.0, at: %d}" % k for k in range(20))
                        + "]\n", ["disturbances: 20 rotor_loss events, expected at most 16"]),
    "timestep 5e-324": ("duration: 5.0e-324\ntimestep: 5.0e-324\n",
                        ["timestep: expected a number >= 1e-06 (s), got 5.0e-324"]),
    "huge delay": ("duration: 1.0\ncontroller: {delay: 1.0e+300}\n",
                   ["controller.delay: 1e+300 s is 1e+303 physics steps, expected at most 10000"]),
    "dryden huge integer": ("duration: 1.0\ndisturbances: [{type: dryden, airspeed: " + "9" * 60 + "}]\n",
                            ["disturbances[0]: Dryden: airspeed x sample_time / L_u", "expected 1e-08 .. 100"]),
    "white force hold": ("duration: 1.0\ndisturbances: [{type: white_force, std: [0.1, 0.1], hold: 1.0e-300}]\n",
                         ["disturbances[0].hold: expected at least the timestep (0.001 s"]),
    "non-JSON params (int)": ('controller: {type: python, factory: "examples.cascaded:make", params: {kp: '
                              + "1" * 30 + "}}\n", ["controller.params.kp: expected a number (integers within 64 bits)"]),
    "non-JSON params (surrogate)": ('controller: {type: python, factory: "examples.cascaded:make", '
                                    'params: {kp: "\\ud800"}}\n', ["controller.params.kp:", "'\\ud800'"]),
    "params name": ('controller: {type: python, factory: "examples.cascaded:make", params: {"k p": 1}}\n',
                    ["controller.params: expected parameter names"]),
    # every 5 ms Riccati knot held: ~1.4 MB a second of horizon (135 GB at the step limit)
    "finite horizon 1000 s": ("duration: 1000.0\ncontroller: {gain: finite_horizon}\n",
                              ["controller.gain: finite_horizon over the run's 1000 s takes 200000 Riccati knots",
                               "expected at most 100000 (500 s)"]),
    "a million seconds": ("duration: 999999.0\n", ["duration: expected at most 100000000 steps, got 999999000"]),
    # the wind's own: blamed where they are (both said `disturbances:`, a block the file did not have)
    "40 wind gusts": ("duration: 1.0\naerodynamics: {preset: half_kg}\nwind: {gusts: ["
                      + ", ".join("{amplitude: [0.1, 0.0], duration: 0.1, start: %d}" % k for k in range(40)) + "]}\n",
                      ["wind.gusts: 40 disturbances (0 under disturbances:, 40 wind.gusts), expected at most 32"]),
    "wind turbulence memory": ("duration: 2000.0\ntimestep: 0.01\ntrajectory: {type: hover}\n"
                               "aerodynamics: {preset: half_kg}\nwind: {turbulence: {sample_time: 0.0001}}\n",
                               ["wind.turbulence.sample_time: the Dryden series hold 3e+07 grid points",
                                "expected at most 10000000"]),
}


@pytest.mark.parametrize("case", sorted(COSTLY))
def test_a_costly_scenario_is_refused_before_any_work_naming_field_value_and_limit(case, tmp_path, capsys):
    text, words = COSTLY[case]
    assert len(text) < 3000 or case == "15000 rotor losses"     # a small file
    run_refused(tmp_path, capsys, text, *words)


@pytest.mark.parametrize("case", ["a million seconds", "timestep 5e-324", "40 dryden", "huge delay"])
def test_check_refuses_the_same_before_its_pre_flight_work(case, tmp_path, capsys):
    # check of a 999,999 s scenario ran ~28 min; 5e-324 s was a ZeroDivisionError in its loop
    text, words = COSTLY[case]
    run_refused(tmp_path, capsys, text, *words, command="check")


def test_run_refuses_a_log_the_disk_cannot_hold_before_its_pre_flight_check(tmp_path, capsys, monkeypatch):
    # a 999,999 s scenario ran ~28 min of pre-flight check before `run` refused it for disk
    import types

    from planquad.experiments import run

    monkeypatch.setattr(run.shutil, "disk_usage", lambda path: types.SimpleNamespace(free=10**6))
    monkeypatch.setattr(run, "check", lambda scenario: pytest.fail("the pre-flight check ran first"))
    run_refused(tmp_path, capsys, "duration: 100000.0\n", "a log of 100000000 steps takes about 30 GB",
                "has 0.001 GB free")


def test_dryden_filters_outside_their_range_are_refused_not_crashed():
    from planquad.sim.turbulence import Dryden

    for airspeed in (1e-12, 1e50):
        with pytest.raises(ValueError, match="airspeed x sample_time / L_u"):
            Dryden(airspeed=airspeed)
    for step in (1e-8, 1.0, 100.0):      # the range's ends discretise to a finite stationary series
        d = Dryden(scale_lengths=(1.0, 1.0), airspeed=step / 0.002)
        assert np.isfinite(d.grid(5000)).all()


def test_a_sweep_shard_holding_too_many_wind_turbulence_series_is_refused(tmp_path, capsys):
    # the wind's turbulence went uncounted: 16 samples of 400 s at 0.1 ms grew to 2 GB, 500 would need 60 GB
    text = ("duration: 400.0\ntimestep: 0.01\ntrajectory: {type: hover}\naerodynamics: {preset: half_kg}\n"
            "wind: {turbulence: {sample_time: 0.0001}}\n"
            "sweep: {samples: 1000, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n")
    (tmp_path / "s.yaml").write_text(text)
    assert main(["sweep", str(tmp_path / "s.yaml"), "-o", str(tmp_path / "out")]) == 2
    one_line_error(capsys.readouterr().err, "for a shard of 500 samples", "lower --shard-size")
    assert not (tmp_path / "out").exists()


def test_a_sweep_of_disturbances_seed_varies_the_wind_turbulence(tmp_path):
    """disturbances.seed set every seeded disturbance's and sensor's seed, not the wind
    turbulence's: a scenario with only wind turbulence was refused, one with both swept one."""
    from planquad.experiments.sweep import sample_overrides
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    scenario = parse_scenario("duration: 1.0\naerodynamics: {preset: half_kg}\nwind: {turbulence: {seed: 1}}\n",
                              source="s.yaml", defaults=default_vehicle())
    overrides = sample_overrides(scenario, ["disturbances.seed"], np.array([7.0]), 0)
    assert overrides["wind.turbulence.seed"] == 7
    # one seed swept by its own path (a grid or `integers`): a whole number, as the file holds it
    assert sample_overrides(scenario, ["wind.turbulence.seed"], np.array([851.0]), 0)["wind.turbulence.seed"] == 851
    assert isinstance(sample_overrides(scenario, ["wind.turbulence.seed"], np.array([3.0]), 0)["wind.turbulence.seed"],
                      int)


def test_a_sweep_shard_holding_too_many_dryden_series_is_refused(tmp_path, capsys):
    # each sample of a shard has its own series: 500 x 200 s at 2 ms = 5e7 points
    text = ("duration: 200.0\ntimestep: 0.01\ntrajectory: {type: hover}\n" + _dryden(1)
            + "sweep: {samples: 1000, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n")
    (tmp_path / "s.yaml").write_text(text)
    assert main(["sweep", str(tmp_path / "s.yaml"), "-o", str(tmp_path / "out")]) == 2
    one_line_error(capsys.readouterr().err, "for a shard of 500 samples", "lower --shard-size")
    assert not (tmp_path / "out").exists()


# --- text from files: printable before any terminal or matplotlib sees it

def test_a_scenario_name_with_an_escape_never_reaches_the_terminal(tmp_path, capsys):
    text = 'name: "evil\\e[2J"\nduration: 0.1\nsweep: {samples: 2, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n'
    for command in ("run", "check"):
        run_refused(tmp_path, capsys, text, "name: expected a name (printable", "'evil\\x1b[2J'", command=command)
    assert main(["sweep", str(tmp_path / "s.yaml"), "-o", str(tmp_path / "out")]) == 2
    one_line_error(capsys.readouterr().err, "'evil\\x1b[2J'")


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    folder = tmp_path_factory.mktemp("short")
    (folder / "s.yaml").write_text('name: "a$x^{$b"\nduration: 0.2\n')
    assert main(["run", str(folder / "s.yaml"), "--log", str(folder / "s.mcap")]) == 0
    return folder / "s.mcap"


def test_dollars_and_escapes_in_names_and_labels_draw_as_text(short_log, tmp_path, capsys):
    # `$` made matplotlib parse mathtext (a ValueError traceback); an escape printed itself
    # through the missing-glyph warning
    assert main(["plot", str(short_log), "-o", str(tmp_path / "a")]) == 0
    labels = ["--label", "x$y_{$\x1b[31m\u3042"]
    assert main(["plot", str(short_log), "-o", str(tmp_path / "b"), *labels]) == 0
    assert main(["report", str(short_log), "-o", str(tmp_path / "r.html"), *labels]) == 0
    assert main(["check", str(short_log.with_suffix(".yaml")), "--plot", str(tmp_path / "m.png")]) == 0
    err = capsys.readouterr().err
    assert "Traceback" not in err and "Glyph" not in err and "\x1b" not in err, err
    page = (tmp_path / "r.html").read_text()
    assert "x$y_{$\\x1b[31m\u3042" in page


def test_figures_take_no_mathtext_and_labels_are_bounded(short_log):
    from planquad.viz.figures import build_figures, load_logs
    from planquad.viz.labels import drawing

    logs = load_logs([short_log], labels=["$" + "y" * 1000 + "\x07"])
    with drawing():
        figures = build_figures(logs)
        figures["fig4_output"].savefig(io.BytesIO(), format="png")
    texts = [t for t in figures["fig4_output"].legends[0].get_texts()]
    assert texts[0].get_text().startswith("$yyy") and len(texts[0].get_text()) <= 161
    assert not texts[0]._parse_math


def test_report_checks_the_video_before_reading_it(short_log, tmp_path, capsys):
    fifo = tmp_path / "v.mp4"
    os.mkfifo(fifo)                   # read, it would hang the test
    assert main(["report", str(short_log), "-o", str(tmp_path / "r.html"), "--video", str(fifo)]) == 2
    one_line_error(capsys.readouterr().err, "not a regular file")
    big = tmp_path / "big.mp4"
    with open(big, "wb") as f:        # sparse: 65 MB on paper
        f.truncate((64 << 20) + 1)
    assert main(["report", str(short_log), "-o", str(tmp_path / "r.html"), "--video", str(big)]) == 2
    one_line_error(capsys.readouterr().err, "67108865 bytes, expected a video to inline of at most 67108864")
    assert not (tmp_path / "r.html").exists()


def _with_records(log, change):
    from log_records import rebuilt, records

    found = records(log.read_bytes())
    change(found)
    return rebuilt(found)


@pytest.mark.parametrize("name", ["files/a\x00b.csv", "files/" + "d/" * 2000 + "x.csv"])
def test_attachments_named_with_a_nul_or_2000_folders_are_refused_in_one_line(name, short_log, tmp_path,
                                                                                capsys):
    path = tmp_path / "x.mcap"
    path.write_bytes(_with_records(short_log, lambda r: r.attachments.append([name, "text/csv", b"0,0,0\n", 0, 0])))
    assert main(["replay", str(path), "--verify"]) == 2
    one_line_error(capsys.readouterr().err, "is not a file name planquad writes")


def test_an_unknown_key_with_an_escape_in_a_foreign_logs_scenario_is_shown_escaped(short_log, tmp_path, capsys):
    def evil(found):
        for attachment in found.attachments:
            if attachment[0] == "scenario.yaml":
                attachment[2] += b'"\\e[2Jevil": 1\n'

    path = tmp_path / "x.mcap"
    path.write_bytes(_with_records(short_log, evil))
    assert main(["replay", str(path), "--verify"]) == 2
    captured = capsys.readouterr()
    assert "\x1b" not in captured.out
    one_line_error(captured.err, "\\x1b[2Jevil: unknown field")


# --- a user's controller: its failures are failed runs, its names checked before the run

class Exits:
    def __init__(self, what, *, signals=(), initial=None):
        self.what, self.signals, self.initial = what, signals, initial

    def initial_states(self, x0):
        if self.initial is not None:
            raise self.initial
        return np.zeros(0)

    def __call__(self, t, x, z, reference):
        if self.what is not None:
            raise self.what
        return np.full((len(x), 2), 0.5)


@planquad.factory
def make_exit_zero(scenario):
    return Exits(SystemExit(0))


@pytest.mark.parametrize("controller, words", [
    (Exits(SystemExit(0)), "raised SystemExit"),
    (Exits(KeyboardInterrupt()), "raised KeyboardInterrupt"),
    (Exits(GeneratorExit()), "raised GeneratorExit"),
    (Exits(None, initial=RuntimeError("no start")), "initial_states raised RuntimeError: no start"),
    (Exits(None, initial=SystemExit(0)), "initial_states raised SystemExit"),
    (Exits(None, signals=('a"b',)), "signals: 'a\"b' is not a name"),
    (Exits(None, signals=("e\x1b[2J",)), "is not a name"),
    (Exits(None, signals=("t",)), "'t' is not a name"),
    (Exits(None, signals=("a", "a")), "a named twice"),
    (Exits(None, signals=tuple(f"s{k}" for k in range(65))), "65 names, expected at most 64"),
])
def test_a_controller_failing_in_any_way_is_a_failed_run_in_one_line(controller, words, tmp_path):
    from planquad.errors import ControllerError

    scenario = planquad.parse_scenario("duration: 0.05\ncontroller: {sampling: step}\n")
    with pytest.raises(ControllerError, match=None) as raised:
        planquad.fly(scenario, controller, log=tmp_path / "x.mcap")
    message = str(raised.value)
    assert words in message and "\n" not in message and "\x1b" not in message, message
    if "signals" in words or "names" in words or "named" in words:
        assert not (tmp_path / "x.mcap").exists()        # refused at the start, before the log


def test_a_controller_raising_systemexit_0_makes_the_command_fail_not_succeed(tmp_path, capsys):
    # it made `run` exit 0 with a 0-step log; named on the command line (trusted), through compare
    (tmp_path / "s.yaml").write_text("duration: 0.05\ncontroller: {sampling: step}\n")
    code = main(["compare", str(tmp_path / "s.yaml"), "--controllers", "test_bounds:make_exit_zero",
                 "-o", str(tmp_path / "out")])
    assert code == 1
    one_line_error(capsys.readouterr().err, "raised SystemExit")


def test_the_vector_env_refuses_nan_and_misshapen_actions():
    from planquad.gym import TrackVectorEnv

    envs = TrackVectorEnv(REPO / "scenarios" / "case_b.yaml", num_envs=3, nthread=1)
    envs.reset(seed=0)
    actions = np.zeros((3, 2))
    actions[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"finite, got nan for env 2 \(component 1\)"):
        envs.step(actions)
    with pytest.raises(ValueError, match=r"shape \(3, 2\), got \(6,\)"):
        envs.step(np.zeros(6))
    assert int(envs.core.k[0]) == 0              # nothing reached MuJoCo
    envs.step(np.zeros((3, 2)))
    assert int(envs.core.k[0]) == 1


# --- signals: 128 + signum from every command, whatever it was doing

@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_sweeps_last_block_still_ends_it_with_128_plus_signum(signum, tmp_path, capsys,
                                                                                  monkeypatch):
    # the block that was flying finishes (the loop looks between blocks), the table is
    # complete: the command used to exit 0
    from planquad.experiments import sweep

    fly = sweep._fly_together

    def signalled(*args, **kwargs):
        columns = fly(*args, **kwargs)
        os.kill(os.getpid(), signum)          # taken by the sweep's handler: a flag
        return columns

    monkeypatch.setattr(sweep, "_fly_together", signalled)
    (tmp_path / "s.yaml").write_text("duration: 0.5\nsweep: {samples: 2, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n")
    assert main(["sweep", str(tmp_path / "s.yaml"), "-o", str(tmp_path / "out")]) == 128 + signum
    err = capsys.readouterr().err
    assert f"planquad: interrupted by {signal.Signals(signum).name}" in err and "Traceback" not in err


@pytest.mark.parametrize("during", ["a sample's run", "between runs"])
def test_sigterm_during_sweep_logs_all_ends_it_with_143(during, tmp_path, capsys, monkeypatch):
    from planquad.experiments import run

    if during == "a sample's run":
        simulate = run.simulate_with

        def signalled(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)      # the run's handler: it stops between blocks
            return simulate(*args, **kwargs)
        monkeypatch.setattr(run, "simulate_with", signalled)
    else:
        loaded = run.run_loaded
        calls = []

        def signalled(*args, **kwargs):
            calls.append(1)
            if len(calls) == 2:
                os.kill(os.getpid(), signal.SIGTERM)  # the command's handler: unwinds at once
            return loaded(*args, **kwargs)
        monkeypatch.setattr(run, "run_loaded", signalled)
    (tmp_path / "s.yaml").write_text("duration: 0.5\nsweep: {samples: 3, vary: {plant.mass: {uniform: [0.9, 1.1]}}}\n")
    assert main(["sweep", str(tmp_path / "s.yaml"), "-o", str(tmp_path / "out"), "--logs", "all"]) == 143
    err = capsys.readouterr().err
    assert "planquad: interrupted by SIGTERM" in err and "Traceback" not in err


def test_a_signal_in_the_last_block_of_a_compared_run_stops_the_comparison_there(tmp_path, capsys, monkeypatch):
    # the run completes (its loop looks between blocks); the controllers after it are not flown
    from planquad.experiments import run

    simulate = run.simulate_with

    def signalled(*args, **kwargs):
        outcome = simulate(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)      # taken by the run's handler: a flag, after its last block
        return outcome
    monkeypatch.setattr(run, "simulate_with", signalled)
    (tmp_path / "s.yaml").write_text("duration: 0.2\n")
    code = main(["compare", str(tmp_path / "s.yaml"), "--controllers", "paper,ff_only", "-o", str(tmp_path / "out")])
    assert code == 143
    err = capsys.readouterr().err
    assert "planquad: compare interrupted by SIGTERM; 1 of 2 controllers flown" in err and "Traceback" not in err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["s-paper.mcap"]     # no figures


def _cpu_seconds(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_a_million_samples_are_checked_ends_the_sweep_within_a_second(signum, tmp_path):
    # the sweep ignored SIGTERM for minutes while it validated its samples (1.4 ms each here).
    # Bounded by work, not wall time: the CPU seconds it spends after the signal.
    (tmp_path / "s.yaml").write_text("duration: 0.1\nsweep: {samples: 1000000, vary: {plant.mass: "
                                     "{uniform: [0.9, 1.1]}}}\n")
    with open(tmp_path / "err.txt", "w") as err_file:
        process = subprocess.Popen([sys.executable, "-m", "planquad.cli", "sweep", str(tmp_path / "s.yaml"), "-o",
                                    str(tmp_path / "out")], cwd=REPO, stdout=subprocess.DEVNULL, stderr=err_file)
    deadline = time.monotonic() + 300
    while _cpu_seconds(process.pid) < 6.0 and time.monotonic() < deadline:   # loading takes ~2 s of it
        time.sleep(0.1)
    before = _cpu_seconds(process.pid)
    process.send_signal(signum)
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    err = (tmp_path / "err.txt").read_text()
    assert usage.ru_utime + usage.ru_stime - before < 1.0, err      # CPU seconds after the signal
    assert process.returncode == 128 + signum, err
    one_line_error(err, f"interrupted by {signal.Signals(signum).name} while checking the sweep's samples",
                   "of 1000000 checked, nothing flown")
    assert not (tmp_path / "out" / "results.csv").exists()


# --- plot of a million steps: bounded memory

def craft_log(path, n: int, *, name: str = "long", block: int = 100_000) -> None:
    """A log of n steps (1 ms apart) written with planquad's own writer: a unit circle, thrusts a
    pure mix of u with arm 1, one spike in F1 at step n // 3 (decimation must keep it)."""
    from planquad.logs.writer import RunLogWriter
    from planquad.sim.records import StepBlock

    meta = {"planquad": "test", **{f"model.{k}": "1.0" for k in ("mass", "gravity", "inertia", "arm")}}
    with RunLogWriter(path, scenario_name=name, scenario_text="duration: 1.0\n", model_xml="<mujoco/>",
                      model_mjb=b"", reference_path=np.zeros((2, 2)), arm=1.0, metadata=meta) as writer:
        for start in range(0, n, block):
            k = min(block, n - start)
            t = (start + np.arange(k)) * 1e-3
            x = np.zeros((k, 6))
            x[:, 0] = np.sign(np.sin(t))
            u = np.column_stack([np.ones(k), 0.1 * x[:, 0]])
            u[(start + np.arange(k)) == n // 3, 1] = 50.0
            cmd = np.column_stack([(u[:, 0] + u[:, 1]) / 2, (u[:, 0] - u[:, 1]) / 2])
            flat = np.zeros((k, 5))
            writer.write_block(StepBlock(t=t, x=x, x_ref=x, flat_X=flat, flat_Z=flat, u_ff=u, u=u,
                                         thrust_cmd=cmd, thrust=cmd, saturated=np.zeros((k, 2)),
                                         kappa_plus=np.full(k, np.nan)))
        writer.write_summary({"scenario": name, "outcome": "completed", "steps": n})


def test_decimation_keeps_every_extreme_of_a_long_curve():
    from planquad.viz.decimate import BUCKETS, MAX_DRAWN, drawn

    n = 1_000_003
    t = np.arange(n) * 1e-3
    y = np.sin(t)
    y[123_457], y[777_777], y[5] = 9.0, -9.0, np.nan
    keep = drawn(t, y)
    assert len(keep) <= 7 * BUCKETS and np.all(np.diff(keep) > 0)
    assert {0, 5, 123_457, 777_777, n - 1} <= set(keep.tolist())
    assert drawn(t[:MAX_DRAWN], y[:MAX_DRAWN]) is None


def test_met_perturbation_in_blocks_is_the_whole_series_bit_for_bit():
    from planquad.controllers import margin
    from planquad.vehicle.params import Vehicle

    rng = np.random.default_rng(0)
    n = 2 * margin.MET_BLOCK + 3       # a last block of 3 steps
    t = np.arange(n) * 1e-3
    x, x_ref = rng.normal(size=(n, 6)), rng.normal(size=(n, 6))
    u, u_ff = rng.normal(size=(n, 2)) + [3, 0], rng.normal(size=(n, 2)) + [3, 0]
    nominal = Vehicle(1.0, 1.0, 1.0, 1.0)
    blocked = margin.met_perturbation(t, x, x_ref, u, u_ff, nominal)
    whole = margin._met(t, x, x_ref, u, u_ff, nominal)
    assert (blocked.view(np.int64) == whole.view(np.int64)).all()


PLOT_PEAK = """
import resource, sys
from planquad.viz import figures
logs = figures.load_logs([sys.argv[1]])
read = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
figures.load_logs = lambda paths, labels=None: logs      # plot what was read: the drawing's own cost
result = figures.plot_logs([sys.argv[1]], sys.argv[2])
print(read, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, len(result.written))
"""


def test_plot_of_a_million_step_log_draws_in_bounded_memory(tmp_path):
    # a million-step log took 0.6-2.4 GB in plot; drawn whole, this one's figures took ~1.3 GB
    # beyond reading it
    log = tmp_path / "long.mcap"
    craft_log(log, 1_000_000)
    result = subprocess.run([sys.executable, "-c", PLOT_PEAK, str(log), str(tmp_path / "figures")], cwd=REPO,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    read_kb, peak_kb, written = map(int, result.stdout.split())
    assert written == 6 and "Traceback" not in result.stderr
    assert peak_kb - read_kb < 150_000, (read_kb, peak_kb)     # the figures: < 150 MB over the read


def test_a_reference_too_fast_to_be_finite_is_not_flyable_even_forced(tmp_path, capsys):
    """Found by the scenario fuzz: a circle's period of 3e-238 s made ω⁴ overflow (an
    OverflowError in the pre-flight check, a LinAlgError in the design when forced)."""
    path = tmp_path / "fast.yaml"
    path.write_text("duration: 0.02\ntrajectory: {type: circle, radius: 1.0, period: 2.933251057363269e-238}\n")
    for argv in (["check", str(path)], ["run", str(path), "--log", str(tmp_path / "a.mcap")],
                 ["run", str(path), "--log", str(tmp_path / "b.mcap"), "--force"]):
        with np.errstate(all="ignore"):
            assert main(argv) == 1, argv
        out, err = capsys.readouterr()
        assert "Traceback" not in err and ("NOT flyable" in out or "not flyable" in err or "not finite" in err), \
            (argv, out, err)
