"""Sensor models: rates, white noise, constant and random-walk biases, counter-based draws."""

import math

import numpy as np
import pytest

from planquad.avionics.sensors import Channel, SensorBank, Sensors

H = 0.001
N_SEEDS = 400          # samples in one bank: the statistics below are over them
STAT_TOLERANCE = 0.15  # relative, on a standard deviation estimated from ~400 draws (3.5 sigma ≈ 0.12)


def _bank(**channels) -> SensorBank:
    return SensorBank([Sensors(**{n: Channel(**{**c, "seed": i}) for n, c in channels.items()})
                       for i in range(N_SEEDS)], H)


def _fly(bank: SensorBank, steps: int, x=None) -> list[dict]:
    x = np.zeros((6, bank.S)) if x is None else x
    return [bank.measure(s, x) for s in range(steps)]


def test_a_channel_measures_at_its_rate_and_holds_between():
    bank = _bank(position={"std": (0.01, 0.02), "rate": 50.0}, rate={"std": (0.1,), "rate": 250.0})
    taken = _fly(bank, 101)
    assert [s for s, m in enumerate(taken) if "position" in m] == [0, 20, 40, 60, 80, 100]
    assert [s for s, m in enumerate(taken) if "rate" in m] == list(range(0, 101, 4))
    np.testing.assert_array_equal(bank.latest["position"], taken[100]["position"])


def test_white_noise_has_its_standard_deviation_per_component():
    bank = _bank(position={"std": (0.01, 0.03)})
    x = np.zeros((6, N_SEEDS))
    x[0], x[2] = 1.0, -2.0                      # measured around the truth
    values = bank.measure(0, x)["position"]
    np.testing.assert_allclose(values.mean(axis=1), [1.0, -2.0], atol=4 * 0.03 / math.sqrt(N_SEEDS))
    np.testing.assert_allclose(values.std(axis=1), [0.01, 0.03], rtol=STAT_TOLERANCE)


def test_a_constant_bias_shifts_every_measurement():
    bank = _bank(attitude={"std": (0.0,), "bias": (0.05,)})
    for taken in _fly(bank, 10):
        np.testing.assert_array_equal(taken["attitude"], 0.05)


def test_a_random_walk_bias_spreads_as_sigma_squared_t():
    walk, rate, steps = 0.2, 100.0, 1001            # 100 measurements 10 ms apart: 1 s of walk
    bank = _bank(rate={"std": (0.0,), "bias_walk": (walk,), "rate": rate})
    taken = _fly(bank, steps)
    final = taken[steps - 1]["rate"][0]            # the bias after 1 s (no noise, truth zero)
    assert np.std(final) == pytest.approx(walk * math.sqrt(1.0), rel=STAT_TOLERANCE)
    increments = np.diff([m["rate"][0] for m in taken if "rate" in m], axis=0)
    assert np.std(increments) == pytest.approx(walk * math.sqrt(1 / rate), rel=STAT_TOLERANCE)


def test_draws_depend_on_seed_and_measurement_only():
    """A bank that starts measuring later (a resumed loop) draws the same values; so do two
    banks; another seed draws others."""
    one = _fly(_bank(position={"std": (0.01, 0.01)}), 3000)
    two = _fly(_bank(position={"std": (0.01, 0.01)}), 3000)
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a["position"], b["position"])
    assert not np.array_equal(one[5]["position"][:, 0], one[5]["position"][:, 1])   # seeds 0 and 1 differ
    assert not np.array_equal(one[5]["position"], one[6]["position"])


def test_a_batch_mixing_rates_is_refused():
    with pytest.raises(ValueError, match="same channels and rates"):
        SensorBank([Sensors(position=Channel(std=(0.1, 0.1), rate=100.0)),
                    Sensors(position=Channel(std=(0.1, 0.1), rate=50.0))], H)
