"""`planquad COMMAND ...` builds COMMAND's parser alone (issue 25, item 3: start-up): every
command line parses, helps and fails exactly as the whole tree's parser has it."""

import contextlib
import io

import pytest

from planquad.cli.app import _parser

LINES = [
    ["run", "s.yaml"], ["run", "s.yaml", "--log", "x.mcap", "--force", "--set", "plant.mass=0.6",
                        "--trust", "a.b", "--log-encoding", "json", "--video", "v.mp4", "--fps", "12"],
    ["run"], ["run", "--help"], ["run", "s.yaml", "--no-such"], ["run", "s.yaml", "--fps", "x"],
    ["render", "l.mcap", "-o", "v.mp4", "--side-by-side", "m.mcap", "--label", "a"], ["render", "l.mcap"],
    ["plot", "a.mcap", "b.mcap", "-o", "out"], ["report", "a.mcap", "-o", "r.html", "--force"],
    ["check", "s.yaml"], ["check", "--help"], ["compare", "s.yaml"], ["compare", "--help"],
    ["sweep", "s.yaml"], ["sweep", "--help"], ["sweep", "s.yaml", "--samples", "x"],
    ["replay", "l.mcap", "--verify", "--tolerance", "1e-9"], ["replay", "--help"],
]


def _parse(parser, argv):
    """(namespace or None, exit code or None, stdout, stderr) of parser.parse_args(argv)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            return vars(parser.parse_args(argv)), None, out.getvalue(), err.getvalue()
        except SystemExit as end:
            return None, end.code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("argv", LINES, ids=" ".join)
def test_one_commands_parser_parses_helps_and_fails_as_the_whole_tree(argv, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    assert _parse(_parser(argv[0]), argv) == _parse(_parser(), argv)


def test_a_word_that_names_no_command_gets_the_whole_trees_parser():
    whole = _parse(_parser(), ["foo"])
    assert whole[1] == 2 and "invalid choice: 'foo'" in whole[3]
    assert _parse(_parser("foo"), ["foo"]) == whole
    assert len(_parser("run")._subparsers._group_actions[0].choices) == 1
    assert len(_parser("foo")._subparsers._group_actions[0].choices) == 8
