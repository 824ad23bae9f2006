"""Bytes a step on the file, and the writer's cost, of each step-record encoding.

    python bench/bench_log_size.py [SCENARIO ...]   (default: case_b, flight_computer, air_and_motors)
    python bench/bench_log_size.py --overhead REPEAT [SCENARIO ...]   (fly without/with a log, interleaved)

Flies each scenario once (`planquad.fly`, its full duration) per encoding and prints the log's
size over its steps (everything in the file: chunks, message indexes, /tf, a controller's JSON
topics, attachments, summary), and the time the writer alone takes to write the same steps'
/planquad/step and /tf records and the named per-step topics again, a ratio to the protobuf record's. Asserts nothing: sizes are exact, times are this machine's (median of 5, interleaved).
"""

from __future__ import annotations

import os
import pathlib
import statistics
import sys
import tempfile
import time

import numpy as np

import planquad
from planquad.logs.writer import ENCODINGS, RunLogWriter


def writer_seconds(steps, encoding: str, path: pathlib.Path, names: dict) -> float:
    start = time.perf_counter()
    with RunLogWriter(path, scenario_name="bench", scenario_text="", model_xml="", model_mjb=b"",
                      reference_path=np.zeros((2, 2)), arm=1.0, metadata={}, encoding=encoding, **names) as log:
        for i in range(0, len(steps), 2000):       # the engines' blocks
            log.write_block(steps.slice(i, i + 2000))
    return time.perf_counter() - start


def topic_bytes(path, n: int) -> dict[str, float]:
    """Each topic's message data over the steps, bytes a step before compression."""
    from mcap.reader import make_reader

    total: dict[str, int] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            total[channel.topic] = total.get(channel.topic, 0) + len(message.data)
    return {topic: size / n for topic, size in total.items() if size > n}


def overhead(paths: list[str], repeat: int) -> None:
    """planquad.fly without a log, with a protobuf log and with a JSON one, interleaved, median of
    `repeat`: the logging cost on the whole run a user starts (pre-flight check and gains included
    in each)."""
    for path in paths:
        scenario = planquad.load_scenario(path)
        folder = pathlib.Path(tempfile.mkdtemp(prefix="planquad-overhead-"))
        runs = {"no log": dict(log=None), **{e: dict(log=folder / f"{e}.mcap", log_encoding=e) for e in ENCODINGS}}
        times = {name: [] for name in runs}
        for _ in range(repeat):
            for name, kwargs in runs.items():
                start = time.perf_counter()
                planquad.fly(scenario, force=True, progress=False, **kwargs)
                times[name].append(time.perf_counter() - start)
        median = {name: statistics.median(values) for name, values in times.items()}
        print(f"{path}: fly, median of {repeat}: no log {median['no log']:.2f} s; "
              + "; ".join(f"{e} log {median[e]:.2f} s (+{100 * (median[e] / median['no log'] - 1):.1f} %)"
                          for e in ENCODINGS))


def main(paths: list[str]) -> None:
    folder = pathlib.Path(tempfile.mkdtemp(prefix="planquad-logsize-"))
    for path in paths:
        scenario = planquad.load_scenario(path)
        sizes, steps = {}, None
        for encoding in ENCODINGS:
            log = folder / f"{scenario.name}-{encoding}.mcap"
            result = planquad.fly(scenario, log=log, force=True, progress=False, log_encoding=encoding)
            steps = result.steps
            sizes[encoding] = os.path.getsize(log) / len(steps)
            read = planquad.read_log(log)
            names = dict(signal_names=read.signal_names, state_names=read.state_names,
                         aero=read.steps.aero is not None, motor_names=read.motor_names)
            topics = topic_bytes(log, len(steps))
            print(f"  {scenario.name} {encoding}: " + ", ".join(f"{t} {b:.1f}" for t, b in topics.items())
                  + " B/step before compression")
        times = {encoding: [] for encoding in ENCODINGS}
        for _ in range(5):
            for encoding in ENCODINGS:
                times[encoding].append(writer_seconds(steps, encoding, folder / "again.mcap", names))
        median = {encoding: statistics.median(values) for encoding, values in times.items()}
        print(f"{path}: {len(steps)} steps")
        for encoding in ENCODINGS:
            print(f"  {encoding:9} {sizes[encoding]:7.1f} B/step   writer {median[encoding] / len(steps) * 1e6:5.2f} "
                  f"us/step ({median[encoding] / median['protobuf']:.2f}x protobuf's)")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--overhead"]:     # bench_log_size.py --overhead REPEAT [SCENARIO ...]
        overhead(sys.argv[3:] or ["scenarios/case_b.yaml", "scenarios/flight_computer.yaml",
                                  "scenarios/air_and_motors.yaml"], int(sys.argv[2]))
        sys.exit()
    main(sys.argv[1:] or ["scenarios/case_b.yaml", "scenarios/flight_computer.yaml", "scenarios/air_and_motors.yaml"])
