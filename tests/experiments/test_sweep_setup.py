"""A sweep's set-up: each sample built once, its text written only when read, its document edited
by copying only the paths set: the same samples, the same text, the same refusals as a deep copy
and an eager YAML dump gave (planquad 0.8.0's route, rebuilt here as the reference)."""

import copy
import pickle

import numpy as np
import pytest

from planquad.errors import ScenarioError
from planquad.experiments import sweep as sweep_module
from planquad.experiments.sweep import run_sweep, sample_overrides, sample_scenario
from planquad.scenario import overrides
from planquad.scenario.loader import parse_scenario
from planquad.scenario.sweep_spec import SweepSpec
from planquad.sim.plant import default_vehicle

FLIGHT = """\
duration: 0.2
plant: {mass: 0.5, gravity: 1.05, inertia: 1.7, arm: 1.01, actuator: {time_constant: 0.001, gain: 0.995}}
controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1], rate: 100, delay: 0.01}
sensors:
  position: {rate: 100, std: [0.002, 0.002], seed: 1}
  rate: {rate: 500, std: 0.005, bias: 0.002, seed: 3}
estimator: {type: kalman}
disturbances:
  - {type: dryden, severity: light, altitude: 10, airspeed: 5, drag: [0.005, 0.005], seed: 4}
"""
# One block at two places (a YAML alias): an edit of plant.mass edits the model's too, as the
# deep copy of planquad 0.8.0 did (it keeps the alias); the shared edit must not split them.
ALIASED = """\
duration: 0.2
model: &vehicle {mass: 1.0, gravity: 1.0, inertia: 1.0, arm: 1.0}
plant: *vehicle
"""
FIELDS = ["plant.mass", "plant.inertia", "controller.Q[0]", "disturbances.seed"]


def scenario(text):
    return parse_scenario(text, source="s.yaml", defaults=default_vehicle())


def eager(base, fields, row, index):
    """A sample as planquad 0.8.0 built it: the document deep-copied, edited, dumped, read."""
    edits = sample_overrides(base, fields, row, index)
    doc = copy.deepcopy({k: v for k, v in overrides.document(base).items() if k != "sweep"})
    doc = overrides.set_fields(doc, edits)
    return base.reader(doc, text=overrides.to_text(doc), source=f"sweep sample {index}",
                       defaults=base.defaults, path=base.path, trust=base.trust, objects=base.objects)


def rows(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.3, 1.2, n), rng.uniform(0.5, 2.5, n), rng.uniform(1, 30, n),
                            rng.integers(0, 1000, n)])


def test_a_sample_equals_the_eager_sample_and_its_text_is_the_eager_text():
    base = scenario(FLIGHT)
    document = copy.deepcopy(overrides.document(base))
    for i, row in enumerate(rows(25)):
        sample, reference = sample_scenario(base, FIELDS, row, i), eager(base, FIELDS, row, i)
        assert not isinstance(sample.__dict__["_text"], str)          # not written yet
        assert sample == reference and repr(sample) == repr(reference)
        assert sample.text == reference.text and isinstance(sample.__dict__["_text"], str)
        assert sample.text is sample.text                               # written once
    assert overrides.document(base) == document                        # the base's document untouched


def test_a_sample_pickles_and_copies_to_the_same_text():
    base = scenario(FLIGHT)
    sample = sample_scenario(base, FIELDS, rows(1)[0], 0)
    text = eager(base, FIELDS, rows(1)[0], 0).text
    for twin in (pickle.loads(pickle.dumps(sample)), copy.deepcopy(sample), copy.copy(sample)):
        assert twin.text == text and twin == sample
    assert sample.text == text


def test_an_aliased_document_is_edited_at_both_places_as_a_deep_copy_edits_it():
    base = scenario(ALIASED)
    row = np.array([0.7])
    sample, reference = sample_scenario(base, ["plant.mass"], row, 0), eager(base, ["plant.mass"], row, 0)
    assert sample == reference and sample.text == reference.text
    assert sample.model.mass == 0.7 == sample.plant.mass                # the alias kept
    assert "&id001" in sample.text


@pytest.mark.parametrize("field, value, message", [      # main's (0.8.0's) messages, word for word
    ("plant.mass", -0.2, "sweep sample 3: plant.mass = -0.2, expected > 0 (narrow the distribution)"),
    ("controller.Q[0]", -1.0, "sweep sample 3: controller.Q[0]: expected a number >= 0, got -1.0"),
    ("disturbances.seed", 2.5, "sweep sample 3: disturbances.seed = 2.5, expected a whole number >= 0"),
    ("plant.actuator.time_constant", -1.0,
     "sweep sample 3: plant.actuator.time_constant = -1, expected > 0 (narrow the distribution)"),
    ("trajectory.radius", 0.0, "sweep sample 3: trajectory.type: expected one of: hover, circle, "
                               "figure_eight, waypoints, rest_to_rest, csv, python, object, retimed, "
                               "got nothing"),
])
def test_a_value_is_refused_by_index_with_the_message_it_had(field, value, message):
    base = scenario(FLIGHT)
    document = copy.deepcopy(overrides.document(base))
    with pytest.raises(ScenarioError) as refused:
        sample_scenario(base, [field], np.array([value]), 3)
    assert str(refused.value) == message
    assert overrides.document(base) == document       # a refused edit leaves the base's document as it was


def test_a_sweep_builds_each_sample_once(monkeypatch):
    """The check's samples fly in every shard here (were: the first shard's only, the others
    built again); beyond KEPT_SAMPLES a shard builds its own: the same table either way."""
    base = scenario(FLIGHT)
    spec = SweepSpec(samples=12, seed=5, vary=(("plant.mass", "uniform", 0.4, 0.6),
                                               ("disturbances.seed", "integers", 0, 100)))
    built = []
    real = sweep_module.sample_scenario
    monkeypatch.setattr(sweep_module, "sample_scenario", lambda *a: built.append(a[3]) or real(*a))
    kept = run_sweep(base, spec, shard_size=5, nthread=1)
    assert sorted(built) == list(range(12))
    built.clear()
    monkeypatch.setattr(sweep_module, "KEPT_SAMPLES", 5)       # the first shard's only
    rebuilt = run_sweep(base, spec, shard_size=5, nthread=1)
    assert sorted(built) == sorted(list(range(12)) + list(range(5, 12)))
    for name, column in kept.columns.items():
        other = rebuilt.columns[name]
        assert column.dtype == other.dtype and (
            np.array_equal(column.view(np.int64), other.view(np.int64)) if column.dtype == float
            else list(column) == list(other)), name


@pytest.mark.parametrize("extra", [False, True])
def test_the_first_command_once_for_a_group_is_each_samples_bit_for_bit(extra):
    from planquad.avionics.flight_computer import _initial_commands
    from planquad.experiments.assemble import initial_state, law_for

    base = scenario(FLIGHT if not extra else FLIGHT.replace(
        "controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1], rate: 100, delay: 0.01}\n",
        "controller: {Q: [10, 10, 10, 10, 10, 10], R: [1, 1], rate: 100, "
        "lag_compensation: {time_constant: 0.001, gain: 0.995}}\n"))
    law = law_for(base).inner
    x0 = np.broadcast_to(initial_state(base), (7, 6))
    each = np.stack([law.initial_command(x) for x in x0], axis=1)
    once = _initial_commands(law, x0)
    assert once.shape == each.shape == (2, 7) and once.flags.c_contiguous
    assert np.array_equal(once.view(np.int64), each.view(np.int64))
    apart = x0 + np.arange(7)[:, None] * 1e-3             # starts that differ: one call each
    assert np.array_equal(_initial_commands(law, apart).view(np.int64),
                          np.stack([law.initial_command(x) for x in apart], axis=1).view(np.int64))


def test_a_family_plant_is_the_compiled_plant_bit_for_bit():
    """Plants derived from one compiled model (mass, inertia) against each compiled alone: every
    field of the model (its MJB), over random draws; an unlike plant (another arm) compiled."""
    import dataclasses

    from planquad.sim.plant import build_plant
    from planquad.sim.plant_family import _mjb, alike_but_mass, plant_family

    base = scenario(FLIGHT)
    rng = np.random.default_rng(3)
    vehicles = [dataclasses.replace(base.plant, mass=float(m), inertia=float(j))
                for m, j in zip(rng.uniform(0.05, 5.0, 40), rng.uniform(0.01, 9.0, 40))]
    vehicles[7] = dataclasses.replace(vehicles[7], arm=0.7)

    def build(i):
        return build_plant(vehicles[i], base.actuator, timestep=base.timestep, integrator=base.integrator,
                           controller_states=("e_X",), artefacts=False)

    built = []
    plants = plant_family(vehicles, lambda i: built.append(i) or build(i),
                          [alike_but_mass(v, vehicles[0]) for v in vehicles])
    assert built == [0, 1, 7]             # the first, the one checked against its derivation, the unlike one
    assert [alike_but_mass(v, vehicles[0]) for v in vehicles].count(False) == 1
    assert sum(p.model is not plants[0].model and p.model.body("vehicle").mass[0] == v.mass
               for p, v in zip(plants, vehicles)) == 39
    for plant, i in zip(plants, range(len(vehicles))):
        assert _mjb(plant.model) == _mjb(build(i).model), i
        index = build(i).index
        assert all(np.array_equal(getattr(plant.index, f), getattr(index, f))
                   for f in ("state", "actuators", "controller"))
