"""`planquad report`: one self-contained page, loaded in a real headless browser (Debian's
chromium through Playwright; .ci/run installs both)."""

import os
import shutil

import pytest

from conftest import REPO, planquad
from planquad.viz.figures import FIGURES


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    scenario = folder / "short.yaml"
    scenario.write_text("name: short\nduration: 1.0\ntrajectory: {type: figure_eight}\n"
                        "plant: {mass: 0.5}\ncontroller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1]}\n")
    for args in (("run", scenario, "--log", folder / "a.mcap", "--video", folder / "a.mp4", "--width", "320",
                  "--height", "240"),
                 ("report", folder / "a.mcap", REPO / "tests/data/v0.1.0/v010_case_b.mcap", "-o",
                  folder / "r.html", "--video", folder / "a.mp4")):
        result = planquad(*args)
        assert result.returncode == 0, result.stderr
    return folder / "r.html"


@pytest.fixture(scope="module")
def small_log(tmp_path_factory) -> bytes:
    """The bytes of a 0.05 s log, for the tests that forge one (each edits its own records)."""
    folder = tmp_path_factory.mktemp("small")
    (folder / "s.yaml").write_text("name: s\nduration: 0.05\ntrajectory: {type: circle}\n")
    assert planquad("run", folder / "s.yaml", "--log", folder / "a.mcap").returncode == 0
    return (folder / "a.mcap").read_bytes()


def test_the_page_is_self_contained(page):
    text = page.read_text()
    assert text.count("<img") == len(FIGURES) and "<video" in text and "data:video/mp4;base64," in text
    for outside in ("http://", "https://", "<script", "<link"):
        assert outside not in text                       # opens offline: nothing to fetch
    assert "name: short" in text and "v010_case_b" in text         # both scenarios, as given


def test_the_page_loads_in_a_headless_browser_without_errors(page):
    required = os.environ.get("PLANQUAD_REQUIRE_BROWSER") == "1"     # .ci/run, once chromium is installed
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None and not required:
        pytest.skip("no chromium (apt-get install chromium; .ci/run does)")
    from playwright import sync_api
    errors = []
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        tab = browser.new_page()
        tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        tab.on("pageerror", lambda e: errors.append(str(e)))
        tab.goto(page.as_uri())
        tab.wait_for_load_state("load")
        images = tab.eval_on_selector_all("img", "els => els.map(e => [e.complete, e.naturalWidth])")
        video = tab.evaluate("""() => new Promise(done => {
            const v = document.querySelector('video');
            if (v.readyState >= 1) return done([v.readyState, v.videoWidth, v.duration, null]);
            v.addEventListener('loadedmetadata', () => done([v.readyState, v.videoWidth, v.duration, null]));
            v.addEventListener('error', () => done([v.readyState, 0, 0, v.error && v.error.code]));
        })""")
        browser.close()
    assert len(images) == len(FIGURES) and all(complete and width > 0 for complete, width in images)
    assert video[3] is None and video[0] >= 1 and video[1] == 320 and video[2] > 0.9, video
    assert errors == []


@pytest.mark.parametrize("field, value", [("error", [1, 2]), ("error", "x"), ("warnings", 5),
                                          ("warnings", "<script>alert(1)</script>")])
def test_a_forged_summary_of_any_shape_makes_a_page_not_a_traceback(tmp_path, small_log, field, value):
    # summary.error a list or a text: AttributeError ('list' object has no attribute 'get');
    # summary.warnings a number: TypeError ('int' object is not iterable)
    import json

    from log_records import rebuilt, records

    log = records(small_log)
    for message in log.messages:
        if message[0] == "/planquad/summary":
            message[3] = json.dumps({**json.loads(message[3]), field: value}).encode()
    (tmp_path / "b.mcap").write_bytes(rebuilt(log))
    result = planquad("report", tmp_path / "b.mcap", "-o", tmp_path / "r.html")
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    page = (tmp_path / "r.html").read_text()
    assert "<script>" not in page
    if field == "warnings":
        import html

        assert f"class='warn'>s: {html.escape(str(value))}</p>" in page


def test_a_scenario_attachment_larger_than_any_scenario_is_named_not_inlined(tmp_path, small_log):
    # a forged log's 200 MB scenario.yaml of '&' made a 1 GB page (html.escape: 5 bytes each)
    from log_records import rebuilt, records

    log = records(small_log)
    for attachment in log.attachments:
        if attachment[0] == "scenario.yaml":
            attachment[2] = b"&" * (2 << 20)
    (tmp_path / "b.mcap").write_bytes(rebuilt(log))
    result = planquad("report", tmp_path / "b.mcap", "-o", tmp_path / "r.html")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "r.html").stat().st_size < 2 << 20
    assert "its scenario.yaml attachment is 2097152 bytes" in (tmp_path / "r.html").read_text()
