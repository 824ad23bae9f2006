"""docs/gym.md runs as written: every example on the page, from the repository root."""

import doctest

import pytest

from conftest import REPO


def test_every_example_in_the_gym_page_runs(monkeypatch):
    pytest.importorskip("stable_baselines3")        # the page's SB3 section (the `rl` extra, CI has it)
    monkeypatch.chdir(REPO)
    failures, tried = doctest.testfile(str(REPO / "docs" / "gym.md"), module_relative=False,
                                       optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                                       raise_on_error=False, report=True)
    assert tried >= 20 and failures == 0, f"{failures} of {tried} examples in docs/gym.md failed"
