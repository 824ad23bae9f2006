import pathlib
import subprocess
import sys

import pytest

from planquad.controllers.weights import LqrWeights
from planquad.vehicle.params import Actuator, Vehicle

REPO = pathlib.Path(__file__).resolve().parent.parent
NOMINAL = Vehicle(mass=1.0, gravity=1.0, inertia=1.0, arm=1.0)
TABLE1_REAL = Vehicle(mass=0.5, gravity=1.05, inertia=1.7, arm=1.01)   # paper Table 1
PAPER_LAG = Actuator(time_constant=0.001, gain=0.995)                  # paper eq. (48)
PAPER_WEIGHTS = LqrWeights(Q=(10.0,) * 6, R=(1.0, 1.0))
RELEASES = REPO / "tests" / "data" / "releases"          # logs and scenarios of earlier releases
# Their MJBs were compiled by MuJoCo 4.1.0, which another MuJoCo does not load as the same model.
written_with_4_1_0 = pytest.mark.skipif(__import__("mujoco").__version__ != "4.1.0",
                                        reason="written with MuJoCo 4.1.0, whose MJB another MuJoCo does not compile")


def planquad(*args, cwd=REPO, timeout=120) -> subprocess.CompletedProcess:
    """The planquad command in a fresh interpreter: its exit code, stdout and stderr."""
    return subprocess.run([sys.executable, "-m", "planquad.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def verify_here(path, capsys, *options: str) -> tuple[int, str, str]:
    """replay --verify (with `options`) in this process: exit code, stdout, and the one line of
    stderr (or '')."""
    from planquad.cli import main

    code = main(["replay", str(path), "--verify", *options])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
    return code, out, err.strip()


def logged_run(folder: pathlib.Path, name: str, text: str, *options: str) -> pathlib.Path:
    """Scenario `text` written to folder/<name>.yaml and flown by `planquad run` (with `options`) to its log."""
    (folder / f"{name}.yaml").write_text(text)
    log = folder / f"{name}.mcap"
    result = planquad("run", folder / f"{name}.yaml", "--log", log, *options)
    assert result.returncode == 0, result.stderr
    return log


def circle_log(name: str, duration: float):
    """A module-scoped fixture: the log `planquad run` writes of scenario `name`, the default
    vehicle on the unit circle (period 12.566 s) for `duration` s (a fresh folder per module)."""

    @pytest.fixture(scope="module")
    def genuine(tmp_path_factory) -> pathlib.Path:
        text = f"name: {name}\ntrajectory: {{type: circle, radius: 1.0, period: 12.566}}\nduration: {duration!r}\n"
        return logged_run(tmp_path_factory.mktemp(name), name, text)

    return genuine


@pytest.fixture
def repo() -> pathlib.Path:
    return REPO


@pytest.fixture(autouse=True, scope="session")
def no_allow_list(tmp_path_factory):
    """The user's own allow-list of trusted modules (docs/api.md, "Trust") is not the tests':
    none, in this process and in every `planquad` it starts."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("config")))
        patch.delenv("PLANQUAD_TRUSTED_MODULES", raising=False)
        yield
