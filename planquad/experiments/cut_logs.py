"""What a log without its summary can hold: a prefix of the file its run writes.

The writer writes each block of steps as its /planquad/step messages, then each named per-step
topic's (a controller's signals and states, the aerodynamics, the motors, in the writer's order),
then the block's /tf; /scene goes out when the file is opened and the summary last. A file cut
short (a killed run) holds the run's records up to some point: with n steps held, in the block
[s, e) that the cut fell in, the topics written before the cut hold their messages of all the
block's steps, at most one topic (the one being written) part of them, and the topics after it
only those of the steps before s. The messages of a topic are checked to be the run's first ones
elsewhere (replay._records_difference); here, their counts, so that a topic deleted or shortened
from a cut log is not taken for the cut. A finished file without a summary (an episode reset
mid-way) holds whole blocks: every topic covers the n steps.

The blocks are the engines' (those of the re-simulation: 2000 steps, cut at each rotor loss), or
a gym episode's (EPISODE_BLOCK steps from its start): a log may have either.
"""

from __future__ import annotations

import pathlib
from collections.abc import Sequence

import numpy as np

from planquad.logs.format import EPISODE_BLOCK, SCENE_TOPIC, STEP_TOPIC, SUMMARY_TOPIC


class Expected:
    """The per-step topics of the log a run writes (the file at `path`, as replay writes it): their
    order within a block and each message's log time."""

    def __init__(self, path: pathlib.Path):
        from mcap.records import Channel, Message

        from planquad.logs.layout import walk
        from planquad.logs.reader import MAX_CHUNK_BYTES, MAX_RECORD_BYTES

        topics: dict[int, str] = {}
        times: dict[str, list[int]] = {}
        with open(path, "rb") as f:
            for record in walk(f, max_record=MAX_RECORD_BYTES, max_chunk=MAX_CHUNK_BYTES):
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    times.setdefault(topics[record.channel_id], []).append(record.log_time)
        once = (SCENE_TOPIC, SUMMARY_TOPIC)
        self.order = tuple(t for t in times if t not in once)        # first messages in file order
        self.times = {t: np.asarray(v, dtype=np.int64) for t, v in times.items()}
        if self.order and self.order[0] != STEP_TOPIC:
            raise AssertionError(f"the writer's first per-step topic is {self.order[0]}, not {STEP_TOPIC}")

    def covered(self, topic: str, steps: int) -> int:
        """Messages of `topic` the run writes for its first `steps` steps."""
        step_times = self.times.get(STEP_TOPIC, np.zeros(0, np.int64))
        if steps >= len(step_times):
            return len(self.times.get(topic, ()))
        times = self.times.get(topic, np.zeros(0, np.int64))
        return int(np.searchsorted(times, step_times[steps], side="left"))


def short_topic(held: dict[str, int], expected: Expected, *, finished: bool, engine_starts: Sequence[int],
                steps_run: int) -> str | None:
    """'its 'T' messages (k) are not those …' for the first per-step topic whose count no file
    the run writes, cut short (or, `finished`, ended after whole blocks), holds, or for a finished
    log of a run that ended without its summary; else None.
    held: the log's messages per topic; engine_starts: the first step of each block of the
    re-simulation; steps_run: the steps it flew (a block ends where it stopped)."""
    n = held.get(STEP_TOPIC, 0)
    if finished and steps_run <= n:
        return (f"its {SUMMARY_TOPIC!r} message is missing: its run ends after the {n} steps it holds, "
                f"and the finished log of a run that ended holds its summary")
    if finished:
        for topic in expected.order[1:]:
            if held.get(topic, 0) != expected.covered(topic, n):
                return (f"its {topic!r} messages ({held.get(topic, 0)}) are not those of its {n} steps "
                        f"({expected.covered(topic, n)}): a finished log holds whole blocks")
        return None
    if n == 0:
        return None
    episode_starts = range(0, max(n, steps_run) + 1, EPISODE_BLOCK)
    first = None
    for starts in (engine_starts, episode_starts):
        found = _out_of_line(held, expected, n, starts, ends_at_n=n in starts or n == steps_run)
        if found is None:
            return None
        first = first or found
    topic, low, high = first
    span = str(low) if low == high else f"{low} to {high}"
    return (f"its {topic!r} messages ({held.get(topic, 0)}) are not those a log cut short after its {n} "
            f"steps holds ({span})")


def _out_of_line(held, expected: Expected, n: int, starts, *, ends_at_n: bool):
    """(topic, fewest, most) for the first topic out of line with a cut in the block that holds
    step n − 1 (from s, the last start before n), else None. Where n is not a block's end, the
    cut fell in its steps, and every later topic holds only the steps before s. A topic after the
    one the cut fell in that holds more than that is the sign that the earlier one was shortened:
    that one is named."""
    s = max((start for start in starts if start < n), default=0)
    partial = None if ends_at_n else STEP_TOPIC      # the topic the cut fell in, once met
    for topic in expected.order[1:]:
        h, whole, base = held.get(topic, 0), expected.covered(topic, n), expected.covered(topic, s)
        if partial is None and h == whole:
            continue
        if partial is None and base <= h < whole:
            partial = topic
            continue
        if partial is not None and h == base:
            continue
        if partial not in (None, STEP_TOPIC) and base < h <= whole:
            return partial, expected.covered(partial, n), expected.covered(partial, n)
        return (topic, base, base) if partial is not None else (topic, base, whole)
    return None
