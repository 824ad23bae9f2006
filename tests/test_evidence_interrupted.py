"""A run "interrupted" where no signal can stop one is not certified (attack31).

A signal ends a run between the engines' blocks (2000 steps, cut at rotor losses), so a genuine
"interrupted" log holds steps up to a block's end. Up to 0.8.0 verify re-derived such a summary
over whatever steps the log held: a run cut after 1234 steps (before a divergence, say), given a
summary "interrupted by SIGINT" made with planquad's own functions, was certified.
"""

import pathlib

import orjson
from conftest import circle_log, verify_here

genuine = circle_log("interrupted", 2.5)


def _interrupted_after(genuine: pathlib.Path, target: pathlib.Path, n: int) -> pathlib.Path:
    """The log of the run's first n steps with the summary a run interrupted there writes, written
    by planquad's own writer from the log's scenario: every record as a run would write it."""
    from planquad.experiments.advice import command_watch
    from planquad.experiments.assemble import law_for, plant_for
    from planquad.experiments.replay import _stats_of
    from planquad.experiments.run import _summary, log_writer
    from planquad.logs.reader import read_log
    from planquad.numerics import ENVIRONMENT_KEYS
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.continuous import Outcome
    from planquad.sim.plant import default_vehicle

    log = read_log(genuine)
    text = log.attachments["scenario.yaml"].decode()
    scenario = parse_scenario(text, source="s", defaults=default_vehicle(), path=genuine.with_suffix(".yaml"))
    law = law_for(scenario)
    steps = log.steps.head(n)
    watch = command_watch(scenario)
    watch.update(steps.thrust_cmd)
    summary = _summary(scenario, law, Outcome("interrupted", n, "interrupted by SIGINT", log.summary["law"]),
                       _stats_of(steps), wall=0.05, watch=watch)
    environment = {k: v for k, v in log.metadata["planquad"].items() if k in ENVIRONMENT_KEYS}
    with log_writer(target, scenario, plant_for(scenario, law), law, text=text, files={}, environment=environment,
                    exclusive=True, states=True, encoding=log.step_encoding) as writer:
        writer.write_block(steps)
        writer.write_summary(orjson.loads(orjson.dumps(summary, option=orjson.OPT_SERIALIZE_NUMPY)))
    return target


def test_interrupted_at_a_blocks_end_verifies(genuine, tmp_path, capsys):
    code, out, err = verify_here(_interrupted_after(genuine, tmp_path / "a.mcap", 2000), capsys)
    assert code == 0 and "all 2000 logged steps reproduced bit for bit, its summary re-derived" in out, err


def test_interrupted_where_no_signal_stops_a_run_is_not_certified(genuine, tmp_path, capsys):
    code, _, err = verify_here(_interrupted_after(genuine, tmp_path / "b.mcap", 1234), capsys)
    assert code == 1 and ("summary.outcome 'interrupted' after 1234 steps, which is no end of a block of its run "
                          "(a signal stops a run between blocks: after 0 steps or after 2000)") in err, err
