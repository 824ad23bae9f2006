"""What each episode flies: the scenario with its disturbances reseeded and, with sample_plants,
a plant drawn from the scenario's `sweep:` block, all from the episode's generator.

Random sweeps (`vary:`): one draw of the distributions, seeded from the generator. Grid sweeps
(`grid:`): a cell picked uniformly from the generator, so that over episodes every cell comes.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planquad.scenario.sweep_spec import SEED_FIELD


@dataclasses.dataclass
class Episode:
    """One episode's scenario, its law and its plant (shared with others where equal)."""

    scenario: object
    law: object
    plant: object


class Episodes:
    """The episodes of one base scenario (sampled per step, planquad.gym's engine)."""

    def __init__(self, base, *, sample_plants: bool):
        from planquad.experiments.assemble import law_for, plant_for

        if sample_plants and base.sweep is None:
            raise ValueError("planquad.gym: sample_plants needs a scenario with a `sweep:` block "
                             "(e.g. scenarios/case_b_monte_carlo.yaml)")
        self.base, self.sample_plants = base, sample_plants
        self.seeded = [i for i, d in enumerate(base.disturbances.items) if hasattr(d, "seed")]
        law = law_for(base)
        self.first = Episode(base, law, plant_for(base, law, artefacts=False))
        spec = base.sweep
        self.cells = spec.draw() if sample_plants and spec.grid else None
        # A sweep of the plant (and seeds) only: one law serves every episode.
        self.shared_law = spec is None or all(f.startswith("plant.") or f == SEED_FIELD for f in spec.fields)

    def draw(self, rng: np.random.Generator, *, reseed: bool, index: int) -> Episode:
        """The next episode: reseed: draw every seeded disturbance's seed from rng; index: the
        episode's number (named in a sample's error)."""
        from planquad.experiments.assemble import law_for, plant_for
        from planquad.experiments.sweep import sample_scenario

        overrides = {}
        if reseed and self.seeded:
            draws = rng.integers(0, 2**31, len(self.seeded))
            overrides = {f"disturbances[{i}].seed": int(v) for i, v in zip(self.seeded, draws)}
        if not self.sample_plants:
            if not overrides:
                return self.first
            return Episode(self.base.with_overrides(overrides), self.first.law, self.first.plant)
        spec = self.base.sweep
        if self.cells is not None:
            row = self.cells[int(rng.integers(0, len(self.cells)))]
        else:
            row = dataclasses.replace(spec, samples=1, seed=int(rng.integers(0, 2**62))).draw()[0]
        scenario = sample_scenario(self.base, spec.fields, row, index)
        if overrides:
            scenario = scenario.with_overrides(overrides)
        law = self.first.law if self.shared_law else law_for(scenario)
        return Episode(scenario, law, plant_for(scenario, law, artefacts=False))
