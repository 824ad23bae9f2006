"""A log's bits do not depend on the CPU: numpy's dispatch and OpenBLAS's kernels are pinned.

Another CPU is emulated the way numpy and OpenBLAS themselves allow: NPY_DISABLE_CPU_FEATURES
removes numpy's AVX-512 kernels and OPENBLAS_CORETYPE picks OpenBLAS's Haswell ones, which is
what an AVX2 machine without AVX-512 (an AMD EPYC of the Zen 2/3 kind) runs. A log and a sweep
table written under one must verify, and equal, under the other; and without the pin
(PLANQUAD_NUMERICS=native) an AVX-512 machine writes other bits, which shows that this test
can see the difference it guards against.
"""

import os
import pathlib
import subprocess
import sys

import pytest
import yaml

from conftest import REPO
from planquad import numerics

AVX2_MACHINE = {"NPY_DISABLE_CPU_FEATURES": " ".join(numerics.NUMPY_ABOVE_V3),
                "OPENBLAS_CORETYPE": numerics.OPENBLAS_CORE}
CASES = {"case_b": 1.0, "flight_computer": 1.0, "case_b_adaptive": 0.5}   # scenario: duration (s)


def _env(extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "PLANQUAD_NUMERICS")}
    return {**env, **extra}


def _planquad(env: dict[str, str], *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "planquad.cli", *map(str, args)], cwd=REPO, env=_env(env),
                          capture_output=True, text=True, timeout=300)


def _short(folder: pathlib.Path, name: str, duration: float, **fields) -> pathlib.Path:
    doc = yaml.safe_load((REPO / "scenarios" / f"{name}.yaml").read_text())
    doc.update(duration=duration, **fields)
    doc.pop("log", None)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


needs_v3 = pytest.mark.skipif(numerics.cpu_level() not in ("x86-64-v3", "x86-64-v4"),
                              reason="bit-portable numerics need an x86-64-v3 CPU (AVX2, FMA)")


def test_cpu_levels_follow_the_flags():
    v3 = frozenset(numerics.V3_FLAGS)
    assert numerics.cpu_level(v3) == "x86-64-v3"
    assert numerics.cpu_level(v3 | set(numerics.V4_FLAGS)) == "x86-64-v4"
    assert numerics.cpu_level(v3 - {"fma"}) == "below x86-64-v3"
    assert numerics.cpu_level(frozenset(numerics.V4_FLAGS)) == "below x86-64-v3"


@needs_v3
def test_the_pin_is_set_before_numpy_loads_and_keeps_what_the_user_set():
    probe = ("import os, planquad, planquad.numerics as n; print(os.environ.get('NPY_DISABLE_CPU_FEATURES'), "
             "os.environ.get('OPENBLAS_CORETYPE'), n.describe()['numpy_kernels'], n.describe()['openblas'], sep='|')")
    first = "import numpy; " + probe

    def run(code, env):
        return subprocess.run([sys.executable, "-c", code], env=_env(env), capture_output=True, text=True,
                              check=True).stdout.strip().split("|")

    assert run(probe, {}) == [" ".join(numerics.NUMPY_ABOVE_V3), "Haswell", "x86-64-v3", "Haswell"]
    assert run(probe, {"OPENBLAS_CORETYPE": "Sandybridge"})[1:4:2] == ["Sandybridge", "Sandybridge"]
    assert run(probe, {"PLANQUAD_NUMERICS": "native"})[:2] == ["None", "None"]
    imported_first = run(first, {})
    assert imported_first[:2] == ["None", "None"]           # too late: numpy chose its kernels
    assert imported_first[2] == ("x86-64-v4" if numerics.cpu_level() == "x86-64-v4" else "x86-64-v3")


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """Logs and a sweep table written under each emulated CPU: {"avx2"|"here": folder}."""
    base = tmp_path_factory.mktemp("numerics")
    scenarios = base / "scenarios"
    scenarios.mkdir()
    paths = [_short(scenarios, name, duration) for name, duration in CASES.items()]
    sweep = _short(scenarios, "case_b_monte_carlo", 1.0, sweep={**yaml.safe_load(
        (REPO / "scenarios/case_b_monte_carlo.yaml").read_text())["sweep"], "samples": 12})
    out = {}
    for where, env in (("avx2", AVX2_MACHINE), ("here", {})):
        folder = base / where
        folder.mkdir()
        for path in paths:
            result = _planquad(env, "run", path, "--log", folder / f"{path.stem}.mcap")
            assert result.returncode == 0, result.stderr
        result = _planquad(env, "sweep", sweep, "-o", folder / "sweep")
        assert result.returncode == 0, result.stderr
        out[where] = folder
    return out


@needs_v3
@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("writer, verifier", [("avx2", "here"), ("here", "avx2")])
def test_a_log_written_under_one_dispatch_verifies_bit_for_bit_under_the_other(written, name, writer, verifier):
    result = _planquad(AVX2_MACHINE if verifier == "avx2" else {}, "replay",
                       written[writer] / f"{name}.mcap", "--verify")
    assert result.returncode == 0, result.stderr
    assert "reproduced bit for bit" in result.stdout
    assert (written[writer] / f"{name}.mcap").read_bytes() != b""


@needs_v3
def test_a_sweep_table_is_the_same_bits_under_either_dispatch(written):
    for name in ("results.csv", "results.parquet"):
        assert (written["avx2"] / "sweep" / name).read_bytes() == (written["here"] / "sweep" / name).read_bytes()


@pytest.mark.skipif(numerics.cpu_level() != "x86-64-v4", reason="needs an AVX-512 machine to differ from AVX2")
def test_without_the_pin_an_avx512_machine_writes_other_bits_and_verify_names_the_kernels(tmp_path):
    """The control: the difference the pin removes is real here, and verify answers it in one
    line naming the kernels (exit 3), never as a forgery; --tolerance measures it."""
    path = _short(tmp_path, "case_b", 1.0)
    log = tmp_path / "native.mcap"
    assert _planquad({"PLANQUAD_NUMERICS": "native"}, "run", path, "--log", log).returncode == 0
    result = _planquad({}, "replay", log, "--verify")
    assert result.returncode == 3, result.stdout + result.stderr
    (line,) = result.stderr.strip().splitlines()
    assert "cannot be proved bit for bit here" in line and "numpy kernels x86-64-v4 (here x86-64-v3)" in line
    assert "OpenBLAS kernels SkylakeX (here Haswell)" in line and "not what its scenario flew" not in line
    measured = _planquad({}, "replay", log, "--verify", "--tolerance", "1e-9")
    assert measured.returncode == 0, measured.stderr
    assert "reproduced within 1e-09 (not bit for bit)" in measured.stdout
    assert _planquad({}, "replay", log, "--verify", "--tolerance", "0").returncode == 1


@pytest.mark.skipif(numerics.cpu_level() != "x86-64-v4", reason="only an AVX-512 machine has kernels to warn of")
def test_numpy_imported_first_is_warned_of_once_naming_the_fix():
    code = "import warnings, numpy; warnings.simplefilter('always'); import planquad, planquad.api"
    result = subprocess.run([sys.executable, "-c", code], env=_env({}), capture_output=True, text=True, check=True)
    assert result.stderr.count("NumericsWarning") == 1, result.stderr
    assert "import planquad before numpy" in result.stderr
    quiet = subprocess.run([sys.executable, "-W", "error", "-c", "import planquad, numpy"], env=_env({}),
                           capture_output=True, text=True)
    assert quiet.returncode == 0, quiet.stderr                # planquad first: pinned, nothing to say
