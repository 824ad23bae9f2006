"""`planquad sweep --engine mjx`: a sweep's samples stepped by MJX on JAX (planquad.sim.mjx_batch).

The same samples, groups and table as the Batch engine (planquad.experiments.sweep): each
group of samples that share their law, start and length is one jit(vmap(scan)) over its
plants. The engine flies the built-in tracking law only (feedforward, LQR or no feedback,
any gain table, lag compensation, rotor limits and lag); anything else is refused before
any work, in one line naming the feature (`unsupported`). Its rows are not bit-identical
to the Batch engine's (docs/sweeps.md, "The MJX engine", states the tolerance measured
per column), so they are not `--verify`-able evidence and do not `--resume`.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from planquad.errors import ScenarioError
from planquad.experiments.sweep import METRICS, SweepResult, _SampleBar, check_samples, sample_groups

INTEGRATORS = ("RK4", "Euler")     # what the comparison with the Batch engine has measured


def unsupported(scenario) -> str | None:
    """The first feature of a (sample) scenario the MJX engine does not fly, in words, or None."""
    from planquad.vehicle.motor import Motor

    options = scenario.controller
    if options.type != "tracking":
        return f"a user's controller (controller.type: {options.type})"
    if scenario.feedback == "mpc":
        return "model-predictive control (controller.feedback: mpc)"
    if scenario.flight_computer is not None:
        return "the flight computer (controller.rate, controller.delay, sensors, estimator, gain: discrete)"
    if scenario.disturbances.air is not None:
        return "aerodynamics and wind (aerodynamics:, wind:)"
    if scenario.disturbances.items:
        kinds = sorted({type(d).__name__ for d in scenario.disturbances.items})
        return f"disturbances ({', '.join(kinds)})"
    if isinstance(scenario.actuator, Motor):
        return "motors with a speed (plant.actuator: motor)"
    if options.integral is not None:
        return "integral action (controller.integral)"
    if options.adaptation is not None:
        return "adaptation (controller.adaptation)"
    if options.feedforward == "drag_aware":
        return "the drag-aware feedforward (controller.feedforward: drag_aware)"
    if scenario.integrator not in INTEGRATORS:
        return f"integrator {scenario.integrator} (the MJX engine flies {' and '.join(INTEGRATORS)})"
    return None


def refuse_unsupported(scenario, what: str = "") -> None:
    """ScenarioError (exit 2) naming the first feature the MJX engine does not fly."""
    feature = unsupported(scenario)
    if feature is not None:
        raise ScenarioError(f"--engine mjx: {what}{feature} is not supported by the MJX engine; "
                            f"use the default engine (--engine batch)")


def run_sweep_mjx(scenario, spec, *, progress=False, stop: Callable[[], bool] | None = None,
                  controller=None, block_steps: int | None = None) -> SweepResult:
    """Every sample of the sweep, stepped by MJX (one jit(vmap(scan)) per group of samples that
    share their law). Returns the SweepResult the Batch engine returns, rows within the
    documented tolerance of its. Once stop() is true the samples not finished get status
    "interrupted" (no checkpoint: an MJX sweep starts again)."""
    from planquad.experiments.progress import Meter, check_progress
    from planquad.scenario.overrides import require_described

    check_progress(progress)
    require_described(scenario)
    if controller is not None:
        raise ScenarioError("--engine mjx: a user's controller is not supported by the MJX engine; "
                            "use the default engine (--engine batch)")
    refuse_unsupported(scenario)
    from planquad.sim.mjx_batch import BLOCK_STEPS   # JAX is imported only once the sweep is accepted

    values = check_samples(scenario, spec, stop)
    fields, S = spec.fields, len(values)
    samples, groups = sample_groups(scenario, fields, values, range(S))
    for i, sample in enumerate(samples):
        refuse_unsupported(sample, f"sample {i}: ")
    bar = _SampleBar(Meter(progress, S * scenario.n_steps, desc="sweep (mjx)", unit="sample",
                           scale=scenario.n_steps), S, scenario.n_steps)
    flying = time.perf_counter()
    columns = {"sample": np.arange(S), **{f: values[:, k] for k, f in enumerate(fields)}}
    parts = []
    for members in groups:
        group = [samples[i] for i in members]
        part = fly_group(group, stop=stop, block_steps=block_steps or BLOCK_STEPS,
                         on_steps=lambda steps, k=len(members): bar.update(steps * k / scenario.n_steps))
        parts.append((members, part))
    bar.close(finished=not (stop is not None and stop()))
    for name in METRICS:
        text = parts[0][1][name].dtype.kind in "UO"
        column = np.empty(S, dtype=object if text else parts[0][1][name].dtype)
        for members, part in parts:
            column[members] = part[name]
        columns[name] = column.astype(str) if name == "status" else column
    from planquad.experiments.progress import Throughput

    flown = columns["steps"][columns["steps"] >= 0]
    return SweepResult(fields, columns, [], None, Throughput(int(flown.sum()), time.perf_counter() - flying))


def fly_group(samples: list, *, stop=None, block_steps: int, on_steps=None) -> dict[str, np.ndarray]:
    """Samples of one flight key under MJX: their METRICS columns."""
    from planquad.experiments.assemble import initial_state, law_for, plant_for
    from planquad.sim.mjx_batch import MjxLoop

    first = samples[0]
    law = law_for(first)
    loop = MjxLoop([plant_for(s, law, artefacts=False) for s in samples], law, initial_state(first),
                   max_position_error=first.abort_position_error)
    status = loop.run(first.n_steps, on_steps, block_steps=block_steps, stop=stop)
    rms, stats = loop.rms(), loop.stats
    diverged = loop.diverged_step >= 0
    rows = {"rms_position_error": loop.rms_position(), "max_position_error": stats["max_position"],
            "rms_X": rms[:, 0], "rms_Z": rms[:, 1], "rms_theta": rms[:, 2],
            "max_abs_theta": stats["max_abs"][:, 2], "saturated_steps": stats["saturated"],
            "peak_thrust": stats["peak"], "steps": stats["steps"],
            "status": np.where(diverged, "diverged", "ok").astype(object),
            "diverged_at": np.where(diverged, loop.diverged_step * first.timestep, np.nan),
            "reason": np.array(loop.reasons, dtype=object)}
    if status == "interrupted":       # no checkpoint: the group's samples are not finished
        unfinished = ~diverged
        rows["status"] = np.where(unfinished, "interrupted", rows["status"]).astype(object)
        for name in ("rms_position_error", "max_position_error", "rms_X", "rms_Z", "rms_theta",
                     "max_abs_theta", "peak_thrust"):
            rows[name] = np.where(unfinished, np.nan, rows[name])
        for name in ("saturated_steps", "steps"):
            rows[name] = np.where(unfinished, -1, rows[name])
        rows["reason"] = np.where(unfinished, "interrupted", rows["reason"]).astype(object)
    rows["status"] = rows["status"].astype(str)
    return rows
