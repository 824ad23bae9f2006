"""The gain schedule's knots solved ahead to a horizon and its Catmull-Rom without a gather: the
bits of the per-block solve and of np.einsum, each knot solved once (issue 25, item 3)."""

import math

import numpy as np
import pytest

from conftest import NOMINAL, PAPER_WEIGHTS
from planquad.controllers.schedule import KNOT_BATCH, GainSchedule, _catmull_rom_weights, catmull_rom
from planquad.controllers.tracking import TrackingLaw
from planquad.reference.shapes import Circle, FigureEight

H = 1e-3            # physics step: tables on its half steps, blocks of 2,000 steps, as the engine
BLOCK = 2000


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).view(np.int64)


def _einsum_reference(knots, i, s):
    """The interpolation as it was: the (n, 4, c) gather and np.einsum over the weights."""
    neighbours = knots[i[:, None] + np.arange(-1, 3)]
    return np.einsum("nk,nkj->nj", _catmull_rom_weights(s), neighbours)


@pytest.mark.parametrize("columns", [12, 16])
def test_catmull_rom_has_the_bits_of_the_einsum_it_replaced(columns):
    rng = np.random.default_rng(25)
    specials = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 1e308, -1e-310, 5e-324])
    for draw in range(60):
        m = int(rng.integers(4, 40))
        knots = rng.standard_normal((m, columns)) * 10.0 ** rng.integers(-3, 4, (m, columns))
        if draw % 3 == 0:            # structural zeros of both signs (hover: K's decoupled entries)
            knots[:, rng.integers(0, columns, 4)] = -0.0
            knots[:, rng.integers(0, columns, 3)] = 0.0
        if draw % 5 == 0:
            knots.flat[rng.integers(0, knots.size, 6)] = rng.choice(specials, 6)
        n = int(rng.choice([1, 2, 3, 7, 200, 4001]))
        i = rng.integers(1, m - 2, n)
        if draw % 2 == 0:
            i = np.sort(i)           # the sorted times of a table (np.repeat's path)
        s = rng.uniform(0, 1, n)
        s[rng.random(n) < 0.2] = 0.0                  # times on a knot: weights (0, 1, 0, 0)
        got, want = catmull_rom(knots, i, s), _einsum_reference(knots, i, s)
        np.testing.assert_array_equal(_bits(got), _bits(want), err_msg=f"draw {draw}")


def _tables(schedule, duration, *, kappa=True, start_command=True):
    """What a run asks of a schedule: the start's command at t = 0, then per block κ⁺ at the step
    starts and K at the half steps (TrackingLaw.tabulate's order)."""
    out = [schedule(np.array([0.0]))] if start_command else []
    n = round(duration / H)
    for start in range(0, n, BLOCK):
        t = (2 * start + np.arange(2 * min(BLOCK, n - start) + 1)) * (H / 2)
        if kappa:
            out.append(schedule.kappa_plus(t[::2]))
        out.append(schedule(t))
        out.append(schedule.zdot_row(t))
    return out


class _Counting(GainSchedule):
    """A GainSchedule that counts how often each knot is solved and in how many calls."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.solved: dict[int, int] = {}
        self.calls = 0

    def _solve(self, t):
        self.calls += 1
        for j in np.round(np.asarray(t) / self.spacing).astype(int).tolist():
            self.solved[j] = self.solved.get(j, 0) + 1
        return super()._solve(t)


@pytest.mark.parametrize("trajectory, spacing, duration", [(Circle(), 0.1, 20.0), (FigureEight(), 0.05, 31.3),
                                                           (Circle(), 0.013, 7.0)], ids=str)
def test_solving_ahead_to_the_horizon_gives_the_bits_of_solving_per_block(trajectory, spacing, duration):
    plain = GainSchedule(trajectory, NOMINAL, PAPER_WEIGHTS, spacing=spacing)
    ahead = _Counting(trajectory, NOMINAL, PAPER_WEIGHTS, spacing=spacing, horizon=duration)
    for a, b in zip(_tables(plain, duration), _tables(ahead, duration), strict=True):
        np.testing.assert_array_equal(_bits(a), _bits(b))
    for until in (0.0, 0.05, 1.0, duration / 2, duration - 0.3, duration):
        assert plain.kappa_min(until) == ahead.kappa_min(until)
    # every knot the run needs solved once, in one call per KNOT_BATCH knots
    last = math.floor(duration / spacing) + 2
    assert ahead.solved == dict.fromkeys(range(-1, last + 1), 1)
    assert ahead.calls == math.ceil((last + 2) / KNOT_BATCH)


def test_without_a_horizon_each_knot_is_solved_once_too():
    """A table's gains ask one knot before its κ⁺ did; that knot is held, not solved again
    (it was: one knot and one more batched call per block)."""
    schedule = _Counting(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.1)
    _tables(schedule, 20.0)
    assert set(schedule.solved.values()) == {1}
    assert schedule.calls == 1 + 2 * 10           # the start's command; per block κ⁺'s new knots, then K's last


def test_a_horizon_shorter_than_the_times_asked_for_solves_what_lies_beyond():
    plain = GainSchedule(FigureEight(), NOMINAL, PAPER_WEIGHTS, spacing=0.05)
    short = GainSchedule(FigureEight(), NOMINAL, PAPER_WEIGHTS, spacing=0.05, horizon=2.5)
    for a, b in zip(_tables(plain, 9.0), _tables(short, 9.0), strict=True):
        np.testing.assert_array_equal(_bits(a), _bits(b))
    # and times asked for out of order (backwards, then a jump) still get their own gains
    for t in (np.arange(0, 400) * 1e-3, np.array([30.0, 30.01]), np.arange(0, 10) * 0.2, np.array([-0.3])):
        np.testing.assert_array_equal(_bits(plain(t)), _bits(short(t)))
        np.testing.assert_array_equal(_bits(plain.kappa_plus(t)), _bits(short.kappa_plus(t)))


def test_integral_action_solved_ahead_keeps_its_bits():
    plain = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.1, integral=(1.0, 2.0))
    ahead = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.1, integral=(1.0, 2.0), horizon=6.0)
    for a, b in zip(_tables(plain, 6.0), _tables(ahead, 6.0), strict=True):
        np.testing.assert_array_equal(_bits(a), _bits(b))
    assert ahead(np.array([1.0])).shape == (1, 2, 8)


def test_the_law_table_with_a_horizon_is_the_table_without():
    def law(horizon):
        return TrackingLaw(Circle(), NOMINAL, GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.1,
                                                           horizon=horizon))
    plain, ahead = law(None), law(4.0)
    for start in range(0, 4000, BLOCK):
        a, b = plain.tabulate(start * H, H / 2, 2 * BLOCK + 1), ahead.tabulate(start * H, H / 2, 2 * BLOCK + 1)
        for field in ("K", "kappa", "x_ref", "u_ff"):
            np.testing.assert_array_equal(_bits(getattr(a, field)), _bits(getattr(b, field)))


def test_the_cache_stays_within_a_batch_when_times_go_backwards():
    """Blocks asked for from the end back to the start (a left extension keeps what it meets):
    the held knots stay within KNOT_BATCH of the first, not the whole run."""
    plain = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.01)
    ahead = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=0.01, horizon=12.0)
    for start in range(12000 - BLOCK // 4, -1, -BLOCK // 4):
        t = (2 * start + np.arange(BLOCK // 2 + 1)) * (H / 2)
        np.testing.assert_array_equal(_bits(plain(t)), _bits(ahead(t)))
        assert len(ahead._K) <= KNOT_BATCH


def test_kappa_min_is_exact_for_any_until_across_batches():
    """The first table's gains ask one knot before its κ⁺ did, when 256 knots are held ahead: the
    knot at the far end must not be let go out of knot order (kappa_min(0) was None from there)."""
    spacing, duration = 0.05, 30.0                      # 603 knots: three batches
    schedule = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=spacing, horizon=duration)
    every = GainSchedule(Circle(), NOMINAL, PAPER_WEIGHTS, spacing=spacing).kappa_plus(
        np.arange(0, 601) * spacing)
    n = round(duration / H)
    for start in range(0, n, BLOCK):
        t = (2 * start + np.arange(2 * min(BLOCK, n - start) + 1)) * (H / 2)
        schedule.kappa_plus(t[::2])
        schedule(t)
        for until in np.linspace(0, t[-1], 9):
            last = math.floor(until / spacing + 1e-9)
            value, at = schedule.kappa_min(float(until))
            j = int(np.argmin(every[:last + 1]))
            assert (value, at) == (every[j], j * spacing), (start, until)
