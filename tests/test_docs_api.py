"""docs/api.md runs as written: every example on the page, from the repository root."""

import doctest

from conftest import REPO


def test_every_example_in_the_api_page_runs(monkeypatch):
    monkeypatch.chdir(REPO)
    (REPO / "logs").mkdir(exist_ok=True)
    failures, tried = doctest.testfile(str(REPO / "docs" / "api.md"), module_relative=False,
                                       optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                                       raise_on_error=False, report=True)
    assert tried > 40 and failures == 0, f"{failures} of {tried} examples in docs/api.md failed"


def test_the_api_page_shows_every_public_name():
    import planquad

    page = (REPO / "docs" / "api.md").read_text()
    missing = [name for name in planquad.__all__ if name not in page]
    assert not missing, f"docs/api.md does not show: {missing}"
