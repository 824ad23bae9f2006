"""Monte Carlo over seeds in one sampled loop, for the estimator's consistency tests (imported by
name, tests/ being on pytest's pythonpath)."""

from __future__ import annotations

import numpy as np

from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.sim.sampled import SampledLoop

SENSORS = ("position", "attitude", "rate")


def seeded_runs(base, runs: int, signals, *, first_seed: int = 0, per_run=lambda i: {}):
    """`runs` samples of scenario `base` flown in one SampledLoop: sample i with disturbances[0].seed
    first_seed + i, sensor j's seed 1000 (j + 1) + i and per_run(i)'s overrides. Returns (x (steps,
    runs, 6), {signal: (steps, runs)}) for the flight computer's `signals`."""
    samples = [base.with_overrides({"disturbances[0].seed": first_seed + i,
                                    **{f"sensors.{c}.seed": 1000 * (j + 1) + i for j, c in enumerate(SENSORS)},
                                    **per_run(i)})
               for i in range(runs)]
    law = law_for(samples[0])
    loop = SampledLoop([plant_for(s, law, artefacts=False) for s in samples], law, initial_state(base),
                       max_position_error=10.0, disturbances=[s.disturbances for s in samples],
                       sensors=[s.sensors for s in samples])
    names = loop.law.signal_names
    xs, kept = [], {name: [] for name in signals}

    def keep(block):
        xs.append(block.x.copy())
        for name in signals:
            kept[name].append(block.signals[:, :, names.index(name)].copy())

    assert loop.run(base.n_steps, keep) == "completed"
    return np.concatenate(xs), {name: np.concatenate(v) for name, v in kept.items()}
