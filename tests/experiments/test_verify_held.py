"""`replay --verify` of an MPC log re-simulates it with the steps between the law's ticks in C
(planquad.sim.native.held), as `planquad run` flew it: the summary says law "python" (the MPC is
a Python law), which verify no longer maps to the Python-only loop for a law with no native
twin. A tampered MPC log is still refused."""

import dataclasses
import pathlib

import numpy as np
import pytest

from planquad.errors import VerifyFailed


@pytest.fixture(scope="module")
def mpc_log(tmp_path_factory) -> pathlib.Path:
    from planquad import load_scenario
    from planquad.experiments.run import run_loaded

    folder = tmp_path_factory.mktemp("held_verify")
    s = load_scenario("scenarios/case_b_mpc.yaml").with_overrides(
        {"duration": 0.5, "controller.delay": 0.01, "log": str(folder / "mpc.mcap")})
    result = run_loaded(s, fly_unflyable=True)
    assert result.outcome.status == "completed" and result.outcome.law == "python"
    return pathlib.Path(s.log)


@pytest.fixture
def loops(monkeypatch):
    """Every SampledLoop verify builds: (native argument, loop.native, loop.loop)."""
    import planquad.sim.sampled as sampled

    built, init = [], sampled.SampledLoop.__init__

    def spy(self, *args, **kwargs):
        init(self, *args, **kwargs)
        built.append((kwargs.get("native"), self.native, self.loop))

    monkeypatch.setattr(sampled.SampledLoop, "__init__", spy)
    return built


def _copy(source: pathlib.Path, target: pathlib.Path, *, steps=lambda s: s, summary=lambda s: s) -> None:
    """The log re-written through the writer a run uses, its steps or summary edited."""
    from planquad.experiments.assemble import law_for, plant_for
    from planquad.experiments.run import log_writer
    from planquad.logs.reader import read_log
    from planquad.numerics import environment
    from planquad.scenario.loader import parse_scenario
    from planquad.sim.plant import default_vehicle

    log = read_log(source)
    text = log.attachments["scenario.yaml"].decode()
    scenario = parse_scenario(text, source="mpc.yaml", defaults=default_vehicle(),
                              path=source.with_name("mpc.yaml"))
    law = law_for(scenario)
    plant = plant_for(scenario, law)
    with log_writer(target, dataclasses.replace(scenario, name=log.metadata["planquad"]["scenario"]), plant, law,
                    text=text, files={}, environment=environment(), exclusive=False) as writer:
        writer.write_block(steps(log.steps))
        writer.write_summary(summary(dict(log.summary)))


def test_verify_of_an_mpc_log_runs_the_held_steps_in_c(mpc_log, loops):
    from planquad.experiments.replay import verify
    from planquad.logs.reader import open_log
    from planquad.sim.native.held import HeldFlightBatchLaw

    assert verify(mpc_log, open_log(mpc_log)).endswith("every other record equal to the log this run writes")
    (native, twin, loop), = loops
    assert native is None and isinstance(twin, HeldFlightBatchLaw) and loop is not None


def test_an_unaltered_copy_verifies_and_one_ulp_is_named(mpc_log, tmp_path, loops):
    from planquad.experiments.replay import verify
    from planquad.logs.reader import open_log
    from planquad.sim.native.held import HeldFlightBatchLaw

    _copy(mpc_log, tmp_path / "copy.mcap")
    verify(tmp_path / "copy.mcap", open_log(tmp_path / "copy.mcap"))

    def alter(steps):
        thrust = steps.thrust_cmd.copy()
        thrust[321, 0] = np.nextafter(thrust[321, 0], np.inf)    # a step between two ticks
        return dataclasses.replace(steps, thrust_cmd=thrust)

    _copy(mpc_log, tmp_path / "altered.mcap", steps=alter)
    with pytest.raises(VerifyFailed, match=r"step 321 \(t = 0\.3210 s\): thrust_cmd\[0\]"):
        verify(tmp_path / "altered.mcap", open_log(tmp_path / "altered.mcap"))
    assert all(isinstance(twin, HeldFlightBatchLaw) for _, twin, _ in loops)


def test_an_mpc_log_claiming_the_native_law_is_refused(mpc_log, tmp_path):
    """summary.law "native": the MPC has no native twin on any machine (its steps between the
    ticks in C do not make its law native): not reproduced, as before."""
    from planquad.experiments.replay import verify
    from planquad.logs.reader import open_log

    _copy(mpc_log, tmp_path / "native.mcap", summary=lambda s: {**s, "law": "native"})
    with pytest.raises(VerifyFailed, match="summary.law: logged 'native', re-derived 'python'"):
        verify(tmp_path / "native.mcap", open_log(tmp_path / "native.mcap"))
