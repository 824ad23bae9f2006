"""A log holds no more than its run writes, give or take: 1.5 million tiny messages on /tf or on a
topic planquad never writes took replay 19 s and 490 MB and verify minutes; refused early now."""

import pathlib
import time

import numpy as np
import pytest

from conftest import REPO, logged_run, planquad
from planquad.logs.reader import MAX_FOREIGN_MESSAGES, MESSAGE_LEAD, read_log
from planquad.logs.writer import RunLogWriter


@pytest.fixture(scope="module")
def genuine(tmp_path_factory) -> pathlib.Path:
    return logged_run(tmp_path_factory.mktemp("extra"), "g", "name: g\nduration: 0.2\n")


def padded(source: pathlib.Path, target: pathlib.Path, topic: str, n: int) -> pathlib.Path:
    """A copy of a log with n extra tiny messages on `topic` (/tf: on the log's own /tf channel)."""
    log = read_log(source)
    parts = dict(log.attachments)
    with RunLogWriter(target, scenario_name="g", scenario_text=parts.pop("scenario.yaml").decode(),
                      model_xml=parts.pop("model.xml").decode(), model_mjb=parts.pop("model.mjb"),
                      reference_path=np.zeros((2, 2)), arm=1.0,
                      metadata={k: v for k, v in log.metadata["planquad"].items() if k != "scenario"},
                      attachments=parts) as writer:
        writer.write_block(log.steps)
        channel = writer._tf_id if topic == "/tf" else writer._channel(topic, "x", "jsonschema", b"{}", "json")
        writer._mcap.add_messages(channel, [int(log.steps.t[-1] * 1e9)] * n, [b"{}"] * n)
        writer.write_summary(log.summary)
    return target


@pytest.mark.parametrize("topic, n, message", [
    ("/tf", 200 + MESSAGE_LEAD + 1, "/tf messages after 200 steps: a run writes at most one a step"),
    ("/junk", MAX_FOREIGN_MESSAGES + 1, "messages on topics planquad never writes (the latest on /junk)"),
    ("/tf", 300_000, "/tf messages after 200 steps"),
])
def test_messages_beyond_what_a_run_writes_are_refused_early_in_one_line(genuine, tmp_path, topic, n, message):
    log = padded(genuine, tmp_path / "p.mcap", topic, n)
    for args in (("replay", log), ("replay", log, "--verify")):
        began = time.monotonic()
        result = planquad(*args)
        assert result.returncode == 2 and message in result.stderr, result.stderr
        assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
        assert time.monotonic() - began < 30


def test_a_few_foreign_messages_still_read_and_every_release_fixture_reads(genuine, tmp_path):
    assert len(read_log(padded(genuine, tmp_path / "few.mcap", "/junk", 10)).steps) == 200
    for fixture in sorted((REPO / "tests" / "data" / "releases").glob("*.mcap")):
        assert len(read_log(fixture).steps) > 0, fixture
