"""Monte Carlo robustness sweeps on one machine: many uncertain plants, one controller.

Every sample is the scenario's plant with some fields drawn (seeded) or taken from a
grid; all samples step together in `mujoco.batch.Batch` (native threads, GIL
released). A batch refuses Python callbacks, so the law here is sampled-data: the
same tabulated law (the controller believes the same nominal model for every
sample, so one table serves all) evaluated at each step's start and held over the
step (zero-order hold), vectorised over the samples.

Not built yet (issue 7): `controller.sampling: step` in `planquad run` (to re-run a
row alone), `--export-sample`, Parquet output, the heatmap, and the Dask engine.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from planquad.errors import ScenarioError

# What a sweep may vary, and how it lands in the scenario.
FIELDS = ("plant.mass", "plant.gravity", "plant.inertia", "plant.arm",
          "plant.actuator.time_constant", "plant.actuator.gain")
DISTRIBUTIONS = ("uniform", "normal", "loguniform")
MAX_SAMPLES = 1_000_000


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """samples drawn from `vary` ({field: (distribution, a, b)}), or the `grid` product."""

    samples: int = 0
    seed: int = 0
    vary: tuple[tuple[str, str, float, float], ...] = ()
    grid: tuple[tuple[str, tuple[float, ...]], ...] = ()

    def __post_init__(self):
        for field, kind, a, b in self.vary:
            _check_field(field)
            if kind not in DISTRIBUTIONS:
                raise ScenarioError(f"sweep.vary.{field}: expected one of {', '.join(DISTRIBUTIONS)}, "
                                    f"got {kind!r}")
            if kind in ("uniform", "loguniform") and not a < b:
                raise ScenarioError(f"sweep.vary.{field}: expected low < high, got [{a}, {b}]")
            if kind == "loguniform" and a <= 0:
                raise ScenarioError(f"sweep.vary.{field}: loguniform needs low > 0, got {a}")
            if kind == "normal" and not b > 0:
                raise ScenarioError(f"sweep.vary.{field}: expected a standard deviation > 0, got {b}")
        for field, values in self.grid:
            _check_field(field)
            if not values:
                raise ScenarioError(f"sweep.grid.{field}: expected at least one value")
        if self.vary and self.grid:
            raise ScenarioError("sweep: give either samples and vary, or a grid, not both")
        if not 0 <= self.samples <= MAX_SAMPLES:
            raise ScenarioError(f"sweep.samples: expected 1..{MAX_SAMPLES}, got {self.samples}")

    @property
    def fields(self) -> list[str]:
        return [f for f, *_ in self.vary] if self.vary else [f for f, _ in self.grid]

    def draw(self) -> np.ndarray:
        """The samples' values, shape (S, len(fields)); the same spec gives the same array."""
        if self.grid:
            return np.array(list(itertools.product(*(values for _, values in self.grid))), dtype=float)
        rng = np.random.default_rng(self.seed)
        columns = []
        for _, kind, a, b in self.vary:     # field order fixes the stream: reproducible
            if kind == "uniform":
                columns.append(rng.uniform(a, b, self.samples))
            elif kind == "normal":
                columns.append(rng.normal(a, b, self.samples))
            else:
                columns.append(np.exp(rng.uniform(math.log(a), math.log(b), self.samples)))
        return np.stack(columns, axis=1)


def _check_field(field: str) -> None:
    if field not in FIELDS:
        raise ScenarioError(f"sweep: unknown field {field!r} (expected one of: {', '.join(FIELDS)})")


def sample_scenario(scenario, fields: list[str], row: np.ndarray, index: int):
    """The scenario with sample `index`'s values; a non-physical value is refused by name."""
    plant, actuator = scenario.plant, scenario.actuator
    for field, value in zip(fields, row.tolist()):
        if not (math.isfinite(value) and value > 0):
            raise ScenarioError(f"sweep sample {index}: {field} = {value:.6g}, expected > 0 "
                                f"(narrow the distribution)")
        name = field.rsplit(".", 1)[1]
        if field.startswith("plant.actuator."):
            if actuator is None or not actuator.lagged:
                raise ScenarioError(f"sweep: {field} needs plant.actuator.time_constant in the scenario")
            actuator = dataclasses.replace(actuator, **{name: value})
        else:
            plant = dataclasses.replace(plant, **{name: value})
    return dataclasses.replace(scenario, plant=plant, actuator=actuator)


@dataclasses.dataclass(frozen=True)
class SweepResult:
    fields: list[str]
    values: np.ndarray          # (S, F)
    rms_error: np.ndarray       # (S,) RMS position error, m
    max_error: np.ndarray       # (S,) max position error, m
    saturated_steps: np.ndarray  # (S,)
    diverged: np.ndarray        # (S,) bool
    diverged_at: np.ndarray     # (S,) s, NaN if not

    def summary(self) -> dict:
        ok = ~self.diverged
        rms = self.rms_error[ok]
        worst = np.sort(rms)[::-1][:max(1, int(math.ceil(0.05 * len(rms))))] if len(rms) else rms
        return {"samples": int(len(self.diverged)),
                "success_rate": float(ok.mean()),
                "success": "completed without diverging (non-finite state or error beyond abort.position_error)",
                "rms_error_percentiles": {f"p{p}": float(np.percentile(rms, p)) for p in (50, 90, 99)}
                if len(rms) else {},
                "rms_error_cvar95": float(worst.mean()) if len(rms) else None}


def run_sweep(scenario, spec: SweepSpec, *, nthread: int = 2, progress: bool = False) -> SweepResult:
    """All samples at once in a mujoco Batch, the law sampled at every step."""
    import mujoco
    from mujoco.batch import Batch
    from tqdm import tqdm

    from planquad.run import initial_state, law_for, plant_for
    from planquad.sim import captured_warnings

    values = spec.draw()
    fields = spec.fields
    plants = [plant_for(sample_scenario(scenario, fields, row, i)) for i, row in enumerate(values)]
    law, x0 = law_for(scenario), initial_state(scenario)
    S, h, n_steps = len(plants), scenario.timestep, scenario.n_steps
    batch = Batch(plants[0].model, nsim=S, nthread=nthread)
    batch.set_models([p.model for p in plants])
    index = plants[0].index
    qpos, qvel, act, ctrl = (batch.bind(name) for name in ("qpos", "qvel", "act", "ctrl"))
    data = mujoco.MjData(plants[0].model)
    for i, plant in enumerate(plants):          # the same start as a single run's
        plant.set_state(data, x0, law.initial_filter_state(x0))
        qpos[i], qvel[i], act[i] = data.qpos, data.qvel, data.act
    low = np.array([p.command_range()[0] for p in plants])
    high = np.array([p.command_range()[1] for p in plants])
    sum_sq, worst = np.zeros(S), np.zeros(S)
    saturated, diverged_at = np.zeros(S, dtype=int), np.full(S, np.nan)
    alive = np.ones(S, dtype=bool)
    bar = tqdm(total=n_steps * S, unit="step", unit_scale=True, desc="sweep", disable=not progress)
    with captured_warnings():      # MuJoCo's warnings mark a sample failed; not printed
        _step_all(batch, law, scenario, index, (qpos, qvel, ctrl), (low, high),
                  (sum_sq, worst, saturated, diverged_at, alive), bar)
    bar.close()
    steps_flown = np.where(np.isnan(diverged_at), n_steps, np.round(diverged_at / h)).clip(1)
    return SweepResult(fields, values, np.sqrt(sum_sq / steps_flown), worst, saturated,
                       ~alive, diverged_at)


def _step_all(batch, law, scenario, index, bound, limits, metrics, bar) -> None:
    """The sampled-data loop over all samples; updates the metric arrays in place."""
    qpos, qvel, ctrl = bound
    low, high = limits
    sum_sq, worst, saturated, diverged_at, alive = metrics
    S, h, n_steps = len(alive), scenario.timestep, scenario.n_steps
    for start in range(0, n_steps, 2000):
        n = min(2000, n_steps - start)
        table = law.tabulate(start * h, h, n)
        for k in range(n):
            x = np.concatenate((qpos, qvel), axis=1)[:, index.state]
            e = x - table.x_ref[k]
            cmd = (table.u_ff[k] - e @ table.K[k][:, :6].T) @ law.mix.T
            ctrl[:, index.actuators] = cmd
            error = np.hypot(e[:, 0], e[:, 2])
            warned = batch.warning.reshape(S, -1).sum(axis=1) > 0
            bad = alive & (~(error <= scenario.abort_position_error)      # NaN counts as bad
                           | ~np.isfinite(x).all(axis=1) | warned)
            diverged_at[bad], alive[bad] = (start + k) * h, False
            sum_sq[alive] += error[alive] ** 2
            worst[alive] = np.maximum(worst[alive], error[alive])
            saturated += (alive & ((cmd < low) | (cmd > high)).any(axis=1))
            batch.step()
        bar.update(n * S)


def write_outputs(result: SweepResult, out_dir, *, force: bool = False) -> list:
    """results.csv (one row per sample), summary.json, rms_histogram.png in out_dir."""
    import csv
    import json
    import pathlib

    from planquad.errors import OutputError

    out = pathlib.Path(out_dir)
    targets = [out / name for name in ("results.csv", "summary.json", "rms_histogram.png")]
    existing = [str(t) for t in targets if t.exists()]
    if existing and not force:
        raise OutputError(f"{existing[0]}: exists; pass --force to overwrite it, or -o another folder")
    out.mkdir(parents=True, exist_ok=True)
    with open(targets[0], "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["sample", *result.fields, "rms_error", "max_error", "saturated_steps",
                         "diverged", "diverged_at"])
        for i in range(len(result.values)):
            writer.writerow([i, *map(repr, result.values[i].tolist()), repr(float(result.rms_error[i])),
                             repr(float(result.max_error[i])), int(result.saturated_steps[i]),
                             bool(result.diverged[i]), repr(float(result.diverged_at[i]))])
    targets[1].write_text(json.dumps(result.summary(), indent=2) + "\n")
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 4.5), dpi=120)
    ax = figure.subplots()
    ok = ~result.diverged
    ax.hist(result.rms_error[ok], bins=min(50, max(5, int(ok.sum() ** 0.5))), color="C0")
    ax.set(xlabel="RMS position error [m]", ylabel="samples",
           title=f"{len(ok)} samples, success rate {ok.mean():.1%}")
    ax.grid(alpha=0.4)
    figure.tight_layout()
    figure.savefig(targets[2])
    return targets
