"""Builders the twin tests share (numpy reference against its native C twin, bit for bit).

Imported by name (tests/ is on pytest's pythonpath), like log_records.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from planquad.avionics.estimator import EstimatorOptions, ExtendedKalmanFilter
from planquad.vehicle.params import Vehicle

EKF_CHANNEL_ROWS = {"position": 2, "attitude": 1, "rate": 1}     # the rows each channel measures


def bits(a) -> np.ndarray:
    """A float array as its float64's int64 bit patterns (NaN payloads, -0.0 told apart); any
    other array (bool, integer) as it is."""
    a = np.asarray(a)
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64) if a.dtype.kind == "f" else a


def load_or_skip(native, what: str) -> None:
    """native.load(), or the calling test skipped where the native unit cannot be built here."""
    from planquad.errors import NativeUnavailable

    try:
        native.load()
    except NativeUnavailable as error:
        pytest.skip(f"no native {what} here: {error}")


def random_ekf(rng, S: int, *, bias: bool, model_error: bool, gravity=(1.0, 9.81),
               zero_noise: float = 0.15) -> tuple[ExtendedKalmanFilter, Vehicle]:
    """A random filter over S samples and its nominal vehicle: gravity drawn from `gravity` (a
    number: that one), process and model-error densities, per-sample σ per channel (with
    probability zero_noise a sensor set of zero noise, R = 0, for about half the channels), the
    gyro's bias walk where bias, random x̂ (S, 6) and step."""
    nominal = Vehicle(mass=rng.uniform(0.03, 3.0),
                      gravity=rng.choice(gravity) if isinstance(gravity, tuple) else gravity,
                      inertia=rng.uniform(1e-4, 2.0), arm=rng.uniform(0.05, 1.0))
    options = EstimatorOptions(process_noise_density=tuple(rng.choice([0.0, 1e-6, 0.3], 3)),
                               model_error=model_error, model_error_density=tuple(rng.uniform(0, 1e-4, 4)))
    zero = zero_noise > 0 and rng.random() < zero_noise
    std = {name: (np.zeros((c, S)) if zero and rng.random() < 0.5 else rng.uniform(1e-4, 0.05, (c, S)))
           for name, c in EKF_CHANNEL_ROWS.items()}
    walk = rng.uniform(0, 0.01, S) if bias else None
    x0 = rng.normal(0, 1.0, (S, 6))
    return ExtendedKalmanFilter(options, nominal, rng.uniform(1e-4, 5e-3), x0, std, gyro_walk=walk), nominal


RUN_STATS = ("sum_sq", "max_abs", "final", "max_position", "peak", "saturated", "steps")


def assert_same_verdicts(a, b, text: str = "") -> None:
    """Two SampledLoops that flew the same samples (native against Python): where and why each
    sample stopped, and every metric, bit for bit."""
    np.testing.assert_array_equal(a.diverged_step, b.diverged_step, err_msg=text)
    assert a.reasons == b.reasons, text
    for name in RUN_STATS:
        np.testing.assert_array_equal(bits(getattr(a.stats, name)), bits(getattr(b.stats, name)),
                                      err_msg=f"{name}\n{text}")


def assert_same_runs(a, b, text: str) -> None:
    """assert_same_verdicts, and the running state the law hands back, bit for bit."""
    assert_same_verdicts(a, b, text)
    state_a, state_b = a.law.state(), b.law.state()       # the flight computer's (and the MPC's)
    assert state_a.keys() == state_b.keys(), text
    for key in state_a:
        np.testing.assert_array_equal(bits(state_a[key]), bits(state_b[key]), err_msg=f"{key}\n{text}")


def resumed_in_the_other_path(plants, law, x0, disturbances, *, first, then, n_steps: int, block_steps: int,
                              max_position_error: float, **options):
    """A SampledLoop on path `first` (its native= argument) stopped at its third stop() poll, its
    checkpoint restored into a fresh loop on path `then` and flown to the end: that loop."""
    from planquad.sim.sampled import SampledLoop

    loop = SampledLoop(plants, law, x0, max_position_error=max_position_error, disturbances=disturbances,
                       native=first, **options)
    calls = iter(range(10))
    assert loop.run(n_steps, lambda b: None, block_steps=block_steps, stop=lambda: next(calls) == 2) == "interrupted"
    resumed = SampledLoop(plants, law, x0, max_position_error=max_position_error, disturbances=disturbances,
                          native=then, **options)
    resumed.restore(loop.checkpoint())
    assert resumed.run(n_steps, lambda b: None, block_steps=block_steps) == "completed"
    return resumed


def assert_same_steps(a, b, extra: tuple[str, ...] = ()) -> None:
    """Two StepBlocks of the same run: every step field (and `extra`'s) as int64 views."""
    from planquad.sim.records import STEP_FIELDS

    assert len(a) == len(b)
    for name in (*STEP_FIELDS, *extra):
        np.testing.assert_array_equal(bits(getattr(a, name)), bits(getattr(b, name)), err_msg=name)


def continuous_runs(s, law, plant, *, block_steps: int) -> dict:
    """The continuous engine's native callback and its Python one, each flying s from its initial
    state (its disturbances, bound 10 m): {native: (outcome, the run's StepBlock)}, native first."""
    from planquad.experiments.assemble import initial_state
    from planquad.sim.continuous import simulate
    from planquad.sim.records import StepBlock

    runs = {}
    for native in (True, False):
        blocks = []
        outcome = simulate(plant, law, n_steps=s.n_steps, x0=initial_state(s), max_position_error=10.0,
                           sink=blocks.append, native=native, disturbances=s.disturbances, block_steps=block_steps)
        runs[native] = outcome, StepBlock.concat(blocks)
    return runs


def sampled_runs(s, law, plants, fields: tuple[str, ...], *, record: bool, block_steps: int) -> dict:
    """The sampled engine's native step and its Python one over the plants, from s's initial
    state (its disturbances for each, bound 1 m): {native: (loop, per block the copied `fields`
    or None where the block kept none)}, native first; asserts each took the path asked."""
    from planquad.experiments.assemble import initial_state
    from planquad.sim.sampled import SampledLoop

    runs = {}
    for native in (True, False):
        loop = SampledLoop(plants, law, initial_state(s), max_position_error=1.0,
                           disturbances=[s.disturbances] * len(plants), native=native, record=record)
        blocks = []
        loop.run(s.n_steps, lambda b: blocks.append(None if b.x is None else tuple(
            getattr(b, name).copy() for name in fields)), block_steps=block_steps)
        assert (loop.native is not None) == native
        runs[native] = loop, blocks
    return runs
