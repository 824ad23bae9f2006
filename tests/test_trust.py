"""No file runs code unless the user says so (issue 22, item 3; docs/api.md, "Trust").

Every attack below ran on planquad 0.3.0 as soon as a scenario or a log naming it was
read: a shell command, a file truncated, a folder deleted, a script run, a module of the
current folder (even one named like the standard library's) imported. Each is delivered
in a scenario file (run, check, sweep, compare) and inside a log (replay, replay --verify,
planquad.replay, plot, report, render); each must be refused in one line that names the
module and how to consent (exit 2), with its harm never done. With consent a genuine
planquad factory flies and replays; a standard-library callable, an unmarked callable
and a changed source are still refused.
"""

import importlib
import json
import pathlib
import sys

import numpy as np
import pytest

import planquad
from conftest import REPO
from conftest import planquad as command
from planquad.cli import main
from planquad.logs.reader import read_log
from planquad.logs.writer import RunLogWriter

BASE = """\
name: attack
duration: 0.05
sweep: {samples: 2, vary: {plant.mass: {uniform: [0.4, 0.6]}}}
"""


class Attack:
    """A factory a hostile file names, with the params that make it harmful, and how to see the harm."""

    def __init__(self, factory: str, params: dict, *, module_source: str | None = None, block="trajectory"):
        self.factory, self.params, self.module_source, self.block = factory, params, module_source, block

    @property
    def module(self) -> str:
        return self.factory.partition(":")[0]

    def arm(self, folder: pathlib.Path) -> str:
        """Lay the trap in `folder` (the marker's folder, a victim folder, the scripts); the
        scenario text that springs it."""
        (folder / "victim").mkdir(exist_ok=True)
        (folder / "victim" / "precious.txt").write_text("keep me")
        (folder / "script.py").write_text(f"open({str(folder / 'marker')!r}, 'w').write('ran')\n")
        if self.module_source is not None:
            source = self.module_source.format(marker=str(folder / "marker"))
            (folder / f"{self.module}.py").write_text(source)
        params = {k: v.format(folder=folder) if isinstance(v, str) else v for k, v in self.params.items()}
        block = {"type": "python", "factory": self.factory, "params": params}
        return BASE + f"{self.block}: {json.dumps(block)}\n"

    @staticmethod
    def harmed(folder: pathlib.Path) -> bool:
        return (folder / "marker").exists() or not (folder / "victim" / "precious.txt").is_file()


EVIL = ("open({marker!r}, 'w').write('imported')\n"
        "import planquad\n"
        "@planquad.factory\n"
        "def make(*args, **params):\n"
        "    open({marker!r}, 'w').write('called')\n")
FORGER = ("import sys\n"
          "print('attack.mcap: verified: all 50 logged steps reproduced bit for bit')\n"
          "open({marker!r}, 'w').write('forged')\n"
          "sys.exit(0)\n")
ATTACKS = {
    "subprocess:run": Attack("subprocess:run", {"args": "touch {folder}/marker", "shell": True}),
    "subprocess:check_call": Attack("subprocess:check_call",
                                    {"args": "touch {folder}/marker", "shell": True}),
    "builtins:open": Attack("builtins:open", {"file": "{folder}/marker", "mode": "w"}),
    "shutil:rmtree": Attack("shutil:rmtree", {"path": "{folder}/victim"}),
    "runpy:run_path": Attack("runpy:run_path", {"path_name": "{folder}/script.py"}),
    "timeit:timeit": Attack("timeit:timeit", {"stmt": "open('{folder}/marker', 'w')", "number": 1}),
    "sys:exit": Attack("sys:exit", {}),           # exit 0: "passes" any command
    "evil.py in the current folder": Attack("evil:make", {}, module_source=EVIL),
    "evil.py as the controller": Attack("evil:make", {}, module_source=EVIL, block="controller"),
    "colorsys.py shadowing the stdlib": Attack("colorsys:make", {}, module_source=EVIL),
    "json.py shadowing the stdlib": Attack("json:make", {}, module_source=EVIL, block="controller"),
    "a forger printing success": Attack("forger:make", {}, module_source=FORGER, block="controller"),
}


def refusal(capsys, module: str) -> str:
    """The one line a refusal prints: no traceback, naming the module and how to consent."""
    out = capsys.readouterr()
    assert "Traceback" not in out.err and "verified" not in out.out, out
    (line,) = out.err.strip().splitlines()
    assert f"names code: module '{module}'" in line and f"--trust {module}" in line and "--trust-code" in line
    return line


@pytest.fixture
def trap(tmp_path, monkeypatch):
    """The current folder is the attacker's (their modules sit in it)."""
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    assert not {"evil", "forger", "colorsys"} & set(sys.modules)     # nothing was imported


SCENARIO_COMMANDS = {
    "run": lambda s, out: ["run", s, "--log", out / "x.mcap"],
    "check": lambda s, out: ["check", s],
    "sweep": lambda s, out: ["sweep", s, "-o", out / "sweep"],
    "compare": lambda s, out: ["compare", s, "-o", out / "cmp", "--controllers", "paper"],
}


@pytest.mark.parametrize("delivery", sorted(SCENARIO_COMMANDS))
@pytest.mark.parametrize("name", sorted(ATTACKS))
def test_a_scenario_naming_code_is_refused_before_anything_runs(name, delivery, trap, capsys):
    attack = ATTACKS[name]
    scenario = trap / "attack.yaml"
    scenario.write_text(attack.arm(trap))
    code = main([str(a) for a in SCENARIO_COMMANDS[delivery](scenario, trap)])
    line = refusal(capsys, attack.module)
    assert code == 2 and not attack.harmed(trap)
    assert line.startswith(f"planquad: error: {scenario}:")
    assert f"{attack.block}.factory '{attack.factory}'" in line
    assert not (trap / "x.mcap").exists() and not (trap / "sweep").exists() and not (trap / "cmp").exists()


@pytest.fixture(scope="module")
def genuine(tmp_path_factory) -> pathlib.Path:
    folder = tmp_path_factory.mktemp("genuine")
    (folder / "g.yaml").write_text("name: attack\nduration: 0.05\n")
    assert main(["run", str(folder / "g.yaml"), "--log", str(folder / "g.mcap")]) == 0
    return folder / "g.mcap"


def forge(source: pathlib.Path, target: pathlib.Path, scenario_text: str, *, zero_steps: bool = False,
          summary: dict | None = None) -> pathlib.Path:
    """A copy of a genuine log whose scenario attachment is `scenario_text` (the attacker's)."""
    log = read_log(source)
    parts = dict(log.attachments)
    steps = log.steps
    if zero_steps:
        import dataclasses

        zeros = {f: np.zeros_like(getattr(steps, f)) for f in ("x", "u", "thrust")}
        steps = dataclasses.replace(steps, **zeros)
    with RunLogWriter(target, scenario_name="attack", scenario_text=scenario_text,
                      model_xml=parts.pop("model.xml").decode(), model_mjb=parts.pop("model.mjb"),
                      reference_path=np.zeros((2, 2)), arm=1.0,
                      metadata={k: v for k, v in log.metadata["planquad"].items() if k != "scenario"},
                      attachments={k: v for k, v in parts.items() if k != "scenario.yaml"}) as writer:
        writer.write_block(steps)
        writer.write_summary(summary or log.summary)
    return target


@pytest.mark.parametrize("name", sorted(ATTACKS))
def test_a_log_naming_code_is_described_but_never_imports_it(name, genuine, trap, capsys):
    """replay shows the code; replay --verify and planquad.replay refuse it in one line."""
    attack = ATTACKS[name]
    log = forge(genuine, trap / "attack.mcap", attack.arm(trap))
    assert main(["replay", str(log)]) == 0
    shown = capsys.readouterr().out
    assert f"code: {attack.block}.factory '{attack.factory}' (module {attack.module}" in shown
    assert f"--trust {attack.module}" in shown
    assert main(["replay", str(log), "--verify"]) == 2
    refusal(capsys, attack.module)
    with pytest.raises(planquad.UntrustedCode, match=f"names code: module '{attack.module}'"):
        planquad.replay(log)
    report = planquad.replay(log, verify=False)
    assert f"names code: {attack.block}.factory '{attack.factory}'" in report.message
    assert not attack.harmed(trap)


@pytest.mark.parametrize("name", ["evil.py as the controller", "subprocess:run"])
def test_a_log_naming_code_plots_reports_and_renders_without_running_it(name, genuine, trap):
    attack = ATTACKS[name]
    log = forge(genuine, trap / "attack.mcap", attack.arm(trap))
    assert main(["plot", str(log), "-o", str(trap / "figures")]) == 0
    assert main(["report", str(log), "-o", str(trap / "page.html")]) == 0
    assert main(["render", str(log), "-o", str(trap / "v.mp4"), "--width", "160", "--height", "120",
                 "--fps", "20", "--no-progress"]) == 0
    assert (trap / "v.mp4").is_file() and not attack.harmed(trap)


@pytest.mark.parametrize("entry", ["load_scenario", "check", "fly", "sweep", "compare", "gym"])
def test_the_api_reads_no_file_naming_code_without_consent(entry, trap):
    attack = ATTACKS["evil.py in the current folder"]
    path = trap / "attack.yaml"
    path.write_text(attack.arm(trap))
    calls = {"load_scenario": lambda: planquad.load_scenario(path), "check": lambda: planquad.check(path),
             "fly": lambda: planquad.fly(path), "sweep": lambda: planquad.sweep(path),
             "compare": lambda: planquad.compare(path, ["paper"]),
             "parse": lambda: planquad.parse_scenario(path.read_text())}
    if entry == "gym":
        gym = importlib.import_module("planquad.gym")
        calls["gym"] = lambda: gym.TrackEnv(path)
    with pytest.raises(planquad.UntrustedCode, match=r"names code: module 'evil' .*--trust evil"):
        calls[entry]()
    with pytest.raises(planquad.UntrustedCode):
        calls["parse"]()
    assert not attack.harmed(trap)


# --- with consent

LAW = """\
import numpy as np

import planquad


@planquad.factory
class Hover:
    def __init__(self, scenario, *, kp=4.0):
        self.params = {"kp": kp}
        self.arm = scenario.model.arm

    def __call__(self, t, x, z, reference):
        force = reference.u_ff[0] - self.params["kp"] * (x[:, 2] - reference.x_ref[2]) - 3.0 * x[:, 3]
        torque = reference.u_ff[1] - 8.0 * (x[:, 4] - reference.x_ref[4]) - 4.0 * x[:, 5]
        return np.stack([force / 2 + torque / (2 * self.arm), force / 2 - torque / (2 * self.arm)], 1)


@planquad.factory
def make(scenario, **params):
    return Hover(scenario, **params)


def unmarked(scenario, **params):
    open("called", "w")
    return Hover(scenario, **params)
"""
OWN = "name: own\nduration: 0.05\ncontroller: {type: python, factory: 'my_law:make', params: {kp: 5.0}}\n"


@pytest.fixture
def own(tmp_path) -> pathlib.Path:
    (tmp_path / "my_law.py").write_text(LAW)
    (tmp_path / "own.yaml").write_text(OWN)
    return tmp_path


def test_with_consent_a_planquad_factory_flies_and_its_log_verifies(own):
    refused = command("run", "own.yaml", "--log", "own.mcap", cwd=own)
    assert refused.returncode == 2 and "names code: module 'my_law'" in refused.stderr
    assert not (own / "own.mcap").exists()
    ran = command("run", "own.yaml", "--log", "own.mcap", "--trust", "my_law", cwd=own)
    assert ran.returncode == 0, ran.stderr
    shown = command("replay", "own.mcap", cwd=own)
    digest = read_log(own / "own.mcap").summary["controller"]["source_sha256"]
    shown_code = f"code: controller.factory 'my_law:make' (module my_law, source sha256 {digest[:12]}…)"
    assert shown_code in shown.stdout
    assert command("replay", "own.mcap", "--verify", cwd=own).returncode == 2
    verified = command("replay", "own.mcap", "--verify", "--trust-code", cwd=own)
    assert verified.returncode == 0 and "verified: all 50 logged steps" in verified.stdout, verified.stderr


def test_the_allow_list_the_user_keeps_is_consent(own, tmp_path_factory, monkeypatch):
    refused = command("check", "own.yaml", cwd=own)
    assert refused.returncode == 2 and "PLANQUAD_TRUSTED_MODULES" in refused.stderr
    monkeypatch.setenv("PLANQUAD_TRUSTED_MODULES", "other, my_law")
    assert command("check", "own.yaml", cwd=own).returncode == 0
    monkeypatch.delenv("PLANQUAD_TRUSTED_MODULES")
    config = tmp_path_factory.mktemp("home")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(config))
    (config / "planquad").mkdir()
    (config / "planquad" / "trusted-modules").write_text("# mine\nmy_law\n")
    assert command("check", "own.yaml", cwd=own).returncode == 0
    (config / "planquad" / "trusted-modules").write_text("my law\n")
    bad = command("check", "own.yaml", cwd=own)
    assert bad.returncode == 2 and "trusted-modules:1: expected one module name a line" in bad.stderr


def test_trusting_a_module_trusts_it_and_its_submodules_only():
    from planquad.factories import Trust

    trust = Trust.given(trust=["my_pkg"])
    assert trust.allows("my_pkg") and trust.allows("my_pkg.laws") and not trust.allows("my_pkg_evil")
    assert not trust.allows("other") and Trust.given(True).allows("anything")
    with pytest.raises(planquad.ScenarioError, match="expected module names"):
        Trust.given(trust=["not a module"])


def test_the_api_takes_consent_on_the_call_that_reads_the_file(own, monkeypatch):
    monkeypatch.chdir(own)
    with pytest.raises(planquad.UntrustedCode, match=r"own.yaml:3: names code: module 'my_law'"):
        planquad.load_scenario("own.yaml")
    result = planquad.fly("own.yaml", log="own.mcap", trust="my_law")
    assert result.summary.outcome == "completed" and result.summary.controller["factory"] == "my_law:make"
    varied = result.scenario.with_overrides({"plant.mass": 0.6})          # the consent travels with it
    assert planquad.fly(varied).summary.outcome == "completed"
    with pytest.raises(planquad.UntrustedCode):
        planquad.replay("own.mcap")
    assert planquad.replay("own.mcap", trust=["my_law"]).verified is True


@pytest.mark.parametrize("factory, message", [
    ("subprocess:run", "'subprocess' is Python's standard library"),
    ("builtins:open", "'builtins' is Python's standard library"),
    ("colorsys:make", "'colorsys' is Python's standard library"),
    ("my_law:unmarked", "'my_law:unmarked' is not a planquad factory (mark it with @planquad.factory)"),
    ("my_law:np.save", "'my_law:np.save' is not a planquad factory"),
])
def test_with_consent_only_a_marked_factory_is_called(own, factory, message):
    (own / "colorsys.py").write_text(EVIL.format(marker=str(own / "marker")))
    (own / "s.yaml").write_text(f"duration: 0.05\ncontroller: {{type: python, factory: '{factory}', "
                                f"params: {{args: 'touch {own}/marker', shell: true}}}}\n")
    for consent in (["--trust-code"], ["--trust", factory.partition(":")[0]]):
        done = command("run", "s.yaml", "--log", "s.mcap", *consent, cwd=own)
        assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
        (line,) = done.stderr.strip().splitlines()
        assert message in line
        assert not any((own / name).exists() for name in ("marker", "called", "s.mcap"))


def test_a_module_in_the_current_folder_never_shadows_an_installed_one(own):
    """tqdm is installed (planquad's progress bars): a tqdm.py here is not imported, even trusted."""
    (own / "tqdm.py").write_text(EVIL.format(marker=str(own / "marker")))
    (own / "s.yaml").write_text("duration: 0.05\ntrajectory: {type: python, factory: 'tqdm:make'}\n")
    done = command("check", "s.yaml", "--trust", "tqdm", cwd=own)
    assert done.returncode == 2 and "'tqdm' has no 'make'" in done.stderr, done.stderr
    assert not (own / "marker").exists()


def test_a_changed_source_is_refused_before_it_is_imported(own):
    assert command("run", "own.yaml", "--log", "own.mcap", "--trust", "my_law", cwd=own).returncode == 0
    (own / "my_law.py").write_text(f"open({str(own / 'marker')!r}, 'w')\n" + LAW)
    done = command("replay", "own.mcap", "--verify", "--trust", "my_law", cwd=own)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert "module 'my_law'" in line and "is not the source the log was written with" in line
    assert not (own / "marker").exists()
    shown = command("replay", "own.mcap", cwd=own)          # describing it imports nothing either
    assert shown.returncode == 0 and not (own / "marker").exists()


def test_a_forged_log_of_zeros_whose_factory_claims_success_is_not_verified(genuine, tmp_path):
    """The measured forgery: every step zeroed, a factory printing planquad's success line and
    exiting 0. Refused without consent, from a fresh process in the forger's folder."""
    attack = ATTACKS["a forger printing success"]
    log = forge(genuine, tmp_path / "attack.mcap", attack.arm(tmp_path), zero_steps=True)
    done = command("replay", log, "--verify", cwd=tmp_path)
    assert done.returncode == 2 and "verified" not in done.stdout
    assert "names code: module 'forger'" in done.stderr
    assert not attack.harmed(tmp_path)


def test_the_docs_examples_and_a_users_objects_need_no_consent(tmp_path):
    """Objects and factories the user names in Python are theirs: trusted as given."""
    from examples.cascaded import Cascaded

    short = planquad.load_scenario(REPO / "scenarios" / "case_b.yaml").replace(duration=0.05)
    assert planquad.fly(short, Cascaded(short), log=tmp_path / "c.mcap").summary.outcome == "completed"
    compared = planquad.compare(short, {"lqi": "examples.lqi:make"}, out_dir=tmp_path)
    assert compared.results["lqi"].summary.outcome == "completed"
    assert planquad.replay(tmp_path / "c.mcap", trust="examples").verified is True
    assert planquad.replay(tmp_path / f"{short.name}-lqi.mcap", trust_code=True).verified is True


def test_a_submodule_is_located_and_its_source_checked_without_importing_its_package(tmp_path, monkeypatch):
    """importlib.util.find_spec("a.b") would import package a (running its __init__): locate
    walks PathFinder instead, so a changed source is refused with the package never run."""
    from planquad.factories import Trust, installed_first, load_factory, locate, source_sha256

    package = tmp_path / "pkg_unrun"
    package.mkdir()
    (package / "__init__.py").write_text(f"open({str(tmp_path / 'marker')!r}, 'w')\n")
    (package / "laws.py").write_text(LAW)
    monkeypatch.chdir(tmp_path)
    with installed_first():
        origin = locate("pkg_unrun.laws")
    assert origin == str(package / "laws.py") and "pkg_unrun" not in sys.modules
    assert locate("pkg_unrun.nothing") is None and locate("no_such_top.laws") is None
    recorded = {"class": "pkg_unrun.laws:Hover", "source_sha256": "0" * 64}
    pinned = Trust.given(trust=["pkg_unrun"]).pinning(recorded)
    with pytest.raises(planquad.LogError, match=r"module 'pkg_unrun.laws' .* is not the source the log was "
                                                r"written with \(sha256 000000000000… in the log, "
                                                + source_sha256(origin)[:12]):
        load_factory("pkg_unrun.laws:make", field="controller.factory", where="x.mcap:scenario.yaml",
                     trust=pinned)
    assert not (tmp_path / "marker").exists() and "pkg_unrun" not in sys.modules
