"""docs/gym.md runs as written: every example on the page, from the repository root.

In a process of its own: its PPO builds a torch network, and torch's sympy imports the standard
library's `colorsys`, a module name tests/test_trust.py checks no test imports."""

import subprocess
import sys

import pytest

from conftest import REPO

RUN = """
import doctest, pathlib
pathlib.Path("logs").mkdir(exist_ok=True)
failures, tried = doctest.testfile("docs/gym.md", module_relative=False,
                                   optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, report=True)
print("RESULT", failures, tried)
"""


def test_every_example_in_the_gym_page_runs():
    pytest.importorskip("stable_baselines3")        # the page's SB3 section (the `rl` extra, CI has it)
    result = subprocess.run([sys.executable, "-c", RUN], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    failures, tried = map(int, result.stdout.splitlines()[-1].split()[1:])
    assert tried >= 20 and failures == 0, f"{failures} of {tried} examples in docs/gym.md failed:\n{result.stdout}"
