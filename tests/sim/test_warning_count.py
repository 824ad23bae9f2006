"""MuJoCo's warnings are read by their count, not their lastinfo (planquad 0.8.0).

mujoco.batch.Batch.warning is (S, mjNWARNING, 2) of mjWarningStat's (lastinfo, number). Up to
0.7.0 the sampled engine (Python and C) and the gym read column 0, lastinfo, as the count: a
warning whose lastinfo is 0 (BADQACC at DOF 0, the X slide; BADCTRL on actuator 0, rotor 1) went
unseen, and a lastinfo > 0 with a cleared count was taken as a warning. Every path now reads the
count; a scenario of a 0.7.0 log (writer 0.7.0: Scenario.warning_field 0) reads lastinfo, as that
release did (planquad.version.BEFORE_WARNING_COUNT; its real log: tests/experiments/test_release_070.py).
"""

import mujoco
import numpy as np
import pytest

from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import parse_scenario
from planquad.sim.plant import default_vehicle
from planquad.sim.records import STEP_FIELDS, StepBlock
from planquad.sim.sampled import WARNINGS, SampledLoop, simulate_sampled

# Case B on the flight computer at the physics rate, a gust of 1e300 N along X at t = 0.02 s:
# MuJoCo warns "Nan, Inf or huge value in QACC at DOF 0" (lastinfo 0, number 1) in step 20.
GUSTED = """
name: case_b_gusted
duration: 1.0
trajectory: {type: circle, radius: 1.0, period: 12.566370614359172}
model: {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
controller: {feedback: lqr, Q: [10, 10, 10, 10, 10, 10], R: [1, 1], rate: 1000}
disturbances: [{type: gust, force: [1.0e+300, 0.0], start: 0.02, duration: 0.001}]
"""
PATHS = {"python": {"native": False}, "native per step": {"native": True, "loop": False},
         "C loop": {"native": True, "loop": True}}
BADQACC, BADCTRL = (int(getattr(mujoco.mjtWarning, name)) for name in ("mjWARN_BADQACC", "mjWARN_BADCTRL"))


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _fly(s, *, warning_field=1, block_steps=2000, **path):
    law = law_for(s)
    blocks = []
    outcome = simulate_sampled(plant_for(s, law), law, n_steps=s.n_steps, x0=initial_state(s),
                               max_position_error=s.abort_position_error, sink=blocks.append,
                               disturbances=s.disturbances, warning_field=warning_field,
                               block_steps=block_steps, **path)
    return outcome, StepBlock.concat(blocks)


def test_a_warning_at_dof_0_stops_the_run_naming_it_in_every_path():
    """The gust's BADQACC at DOF 0 (lastinfo 0) ends the run at the step after it with a reason
    naming it, in the Python per-step path and in both native paths, every record bit for bit;
    read as 0.7.0 did (warning_field 0), the same steps end on the position bound instead."""
    s = parse_scenario(GUSTED, source="gusted.yaml", defaults=default_vehicle())
    assert s.warning_field == 1
    for field, expected in ((1, "MuJoCo warning: "), (0, "position error ")):
        runs = {name: _fly(s, warning_field=field, **path) for name, path in PATHS.items()}
        for name, (outcome, steps) in runs.items():
            assert outcome.status == "diverged" and outcome.steps == 21 == len(steps), (name, outcome)
            assert outcome.reason.startswith(expected) and "t = 0.0210 s" in outcome.reason, (name, outcome)
            if field == 1:      # the warnings raised before that step, not those of the block's later ones
                assert outcome.reason.startswith("MuJoCo warning: mjWARN_BADQACC in the step before"), outcome
            else:
                assert "mjWARN" not in outcome.reason, (name, outcome)
            assert outcome.law == ("python" if name == "python" else "native")
        reference = runs["python"][1]
        for name, (outcome, steps) in list(runs.items())[1:]:
            assert outcome.reason == runs["python"][0].reason, name
            for column in STEP_FIELDS:
                np.testing.assert_array_equal(_bits(getattr(steps, column)), _bits(getattr(reference, column)),
                                              err_msg=f"{name}: {column}")


@pytest.mark.parametrize("path", PATHS)
def test_the_reason_names_the_warnings_before_the_stop_whatever_the_blocks(path):
    """The diverged sample is stepped on to its block's end (its later steps do not count), and
    raises BADQPOS, BADQVEL and BADCTRL there: the reason names what stopped it, at any block
    size. (0.7.0 named the warnings at the block's end: its logs are re-derived so.)"""
    s = parse_scenario(GUSTED, source="gusted.yaml", defaults=default_vehicle())
    reasons = {steps: _fly(s, block_steps=steps, **PATHS[path])[0].reason for steps in (21, 22, 25, 2000)}
    assert len(set(reasons.values())) == 1, reasons
    assert reasons[2000].startswith("MuJoCo warning: mjWARN_BADQACC in the step before t = 0.0210 s ("), reasons


def test_the_gust_warns_at_dof_0_with_lastinfo_0():
    """What the fix rests on, measured: MuJoCo's own record of the gust's warning."""
    s = parse_scenario(GUSTED, source="gusted.yaml", defaults=default_vehicle())
    law = law_for(s)
    loop = SampledLoop([plant_for(s, law)], law, initial_state(s), max_position_error=s.abort_position_error,
                       disturbances=[s.disturbances], native=False)
    loop.run(s.n_steps, lambda block: None)
    lastinfo, number = loop.batch.warning[0, BADQACC]
    assert lastinfo == 0 and number >= 1
    assert loop.diverged_step[0] == 21 and "mjWARN_BADQACC" in loop.reasons[0]


HOVER = "duration: 0.3\ntrajectory: {type: hover}\ncontroller: {sampling: step}\n"
FLIGHT = "duration: 0.3\ntrajectory: {type: hover}\ncontroller: {rate: 500}\n"


@pytest.mark.parametrize("text", [HOVER, FLIGHT], ids=["law", "flight computer"])
@pytest.mark.parametrize("field", [1, 0])
def test_warnings_are_read_by_their_count_not_their_lastinfo(text, field):
    """Warnings planted in the batch between blocks: sample 0 a BADCTRL on actuator 0 (lastinfo
    0, number 1, as MuJoCo records rotor 1's), sample 1 a BADQACC with lastinfo 4 and a cleared
    count, sample 2 none. Read by the count, sample 0 stops at the next block's first step
    naming its warning and samples 1 and 2 fly on; read by lastinfo (0.7.0's), the other way
    round. Every path agrees on every verdict, reason and record."""
    s = parse_scenario(text, source="hover.yaml", defaults=default_vehicle())
    law = law_for(s)
    plants = [plant_for(s, law, artefacts=False) for _ in range(3)]
    results = {}
    for name, path in PATHS.items():
        loop = SampledLoop(plants, law, initial_state(s), max_position_error=1.0,
                           disturbances=[s.disturbances] * 3, warning_field=field, **path)
        records = []

        def plant_warnings(block, loop=loop, records=records):
            records.append([a.copy() for a in (block.x, block.u, block.cmd, block.alive)])
            if block.start == 0:
                loop.batch.warning[0, BADCTRL] = (0, 1)
                loop.batch.warning[1, BADQACC] = (4, 0)
        loop.run(s.n_steps, plant_warnings, block_steps=100)
        results[name] = loop, records
    warned, clean = (0, 1) if field == 1 else (1, 0)
    expected = WARNINGS[BADCTRL] if field == 1 else WARNINGS[BADQACC]
    for name, (loop, _) in results.items():
        assert loop.diverged_step[warned] == 100, (name, loop.diverged_step)
        assert loop.reasons[warned].startswith(f"MuJoCo warning: {expected} in the step before t = 0.1000 s"), \
            (name, loop.reasons[warned])
        assert loop.diverged_step[clean] == loop.diverged_step[2] == -1, (name, loop.diverged_step)
    python, _ = results["python"]
    for name, (loop, records) in results.items():
        assert loop.reasons == python.reasons and (loop.diverged_step == python.diverged_step).all(), name
        for mine, theirs in zip(records, results["python"][1]):
            for a, b in zip(mine, theirs):
                np.testing.assert_array_equal(a if a.dtype == bool else _bits(a), b if b.dtype == bool else _bits(b),
                                              err_msg=name)


def test_a_warning_field_other_than_the_two_columns_is_refused():
    s = parse_scenario(HOVER, source="hover.yaml", defaults=default_vehicle())
    law = law_for(s)
    for field in (2, -1, True, 1.0):
        with pytest.raises(ValueError, match="warning_field"):
            SampledLoop([plant_for(s, law)], law, initial_state(s), max_position_error=1.0,
                        disturbances=[s.disturbances], warning_field=field)


def test_a_scenario_of_a_log_of_0_7_0_or_earlier_reads_lastinfo_and_its_variants_too():
    from planquad.version import BEFORE_WARNING_COUNT, RELEASES

    assert BEFORE_WARNING_COUNT == RELEASES[:-1]
    for writer, field in (("0.7.0", 0), ("0.3.0", 0), ("0.8.0", 1), (None, 1)):
        s = parse_scenario(HOVER, source="hover.yaml", defaults=default_vehicle(), writer=writer)
        assert s.warning_field == field, writer
        assert s.with_overrides({"plant.mass": 0.6}).warning_field == field, writer
