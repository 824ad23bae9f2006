"""What a log's metadata records of the environment, read without threadpoolctl or
importlib.metadata's search at a run's start (issue 25, item 3): the same strings as theirs;
and a run that renders nothing loads no OpenGL."""

import importlib.metadata
import os
import subprocess
import sys

import pytest
from threadpoolctl import threadpool_info

from planquad import numerics


def threadpoolctl_cores() -> str:
    cores = sorted({str(info.get("architecture") or "unknown") for info in threadpool_info()
                    if info.get("internal_api") == "openblas"})
    return ",".join(cores) or "none"


def test_openblas_cores_are_threadpoolctls():
    import numpy  # noqa: F401

    assert numerics.openblas_cores() == threadpoolctl_cores()


def test_openblas_cores_with_scipys_openblas_loaded_too():
    code = ("import planquad, numpy, scipy.linalg; from planquad import numerics; "
            "from threadpoolctl import threadpool_info; "
            "print(numerics.openblas_cores()); "
            "print(','.join(sorted({str(i.get('architecture') or 'unknown') for i in threadpool_info() "
            "if i.get('internal_api') == 'openblas'})) or 'none')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert len(out) == 2 and out[0] == out[1]


@pytest.mark.parametrize("name", ["numpy", "scipy", "mujoco", "PyYAML", "mcap", "no-such-distribution-here"])
def test_installed_version_is_importlib_metadatas(name):
    try:
        expected = importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        expected = "none"
    assert numerics.installed_version(name) == expected


def test_a_run_starts_without_threadpoolctl_or_opengl(tmp_path):
    code = ("import sys; from planquad.cli.app import main; "
            f"sys.argv = ['planquad', 'run', 'scenarios/case_a.yaml', '--log', {str(tmp_path / 'a.mcap')!r}]; "
            "code = main(); "
            "print(code, *sorted(m for m in ('threadpoolctl', 'OpenGL', 'glfw', "
            "'mujoco.egl') if m in sys.modules))")
    from conftest import REPO

    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}     # planquad picks the backend
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO,
                         env=env)
    assert out.stdout.split()[-1] == "0", out.stdout


def test_main_called_from_python_keeps_opengl_for_what_follows(tmp_path):
    code = ("import sys; from planquad.cli.app import main; "
            f"code = main(['run', 'scenarios/case_a.yaml', '--log', {str(tmp_path / 'a.mcap')!r}]); "
            "import mujoco.rendering.classic.gl_context as g; print(code, hasattr(g, 'GLContext'))")
    from conftest import REPO

    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO,
                         env=env)
    assert out.stdout.split()[-2:] == ["0", "True"], out.stdout
