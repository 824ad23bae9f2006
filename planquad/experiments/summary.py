"""A run's summary as typed objects, and a run's steps as a table.

The log's /planquad/summary message is a JSON object (docs/log-format.md);
`RunSummary` is the same content with names and types. It also reads like that
mapping (`summary["error"]["max_position_error"]`), as the JSON does.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

STATE_NAMES = ("X", "Xdot", "Z", "Zdot", "theta", "thetadot")


@dataclasses.dataclass(frozen=True)
class AxisError:
    """One tracked coordinate's error e = x − x_ref over the counted steps."""

    max_abs: float
    rms: float
    final: float
    unit: str


@dataclasses.dataclass(frozen=True)
class TrackingError:
    """The tracking metrics: per axis, and of the position error ‖(e_X, e_Z)‖ (m)."""

    X: AxisError
    Z: AxisError
    theta: AxisError
    max_position_error: float
    rms_position_error: float
    saturated_steps: int
    peak_thrust: float


@dataclasses.dataclass(frozen=True)
class Margin:
    """Eq. (40)'s certified margin κ⁺ at its smallest along the reference (1/s), and where (s)."""

    kappa_plus_min: float
    at: float


@dataclasses.dataclass(frozen=True)
class RunSummary:
    """How a run ended and how well it tracked (the log's /planquad/summary, typed)."""

    scenario: str
    outcome: str               # completed | diverged | interrupted
    reason: str
    steps: int
    simulated_time: float      # s
    timestep: float            # s
    integrator: str
    feedback: str
    law: str                   # native | python: which code evaluated the law
    controller: dict           # the controller's options, or a user's controller's identity
    error: TrackingError
    lyapunov_margin: Margin | None
    wall_time: float           # s
    real_time_factor: float | None
    raw: dict = dataclasses.field(repr=False, compare=False, default_factory=dict)

    @classmethod
    def from_dict(cls, summary: dict) -> "RunSummary":
        e = summary["error"]
        axes = {name: AxisError(**{k: e[name][k] for k in ("max_abs", "rms", "final", "unit")})
                for name in ("X", "Z", "theta")}
        margin = summary.get("lyapunov_margin")
        return cls(
            scenario=summary["scenario"], outcome=summary["outcome"], reason=summary.get("reason", ""),
            steps=int(summary["steps"]), simulated_time=float(summary["simulated_time"]),
            timestep=float(summary["timestep"]), integrator=summary["integrator"],
            feedback=summary["feedback"], law=summary.get("law", ""), controller=dict(summary["controller"]),
            error=TrackingError(**axes, max_position_error=float(e["max_position_error"]),
                                rms_position_error=float(e.get("rms_position_error", math.nan)),
                                saturated_steps=int(e["saturated_steps"]), peak_thrust=float(e["peak_thrust"])),
            lyapunov_margin=None if margin is None else Margin(float(margin["kappa_plus_min"]), float(margin["at"])),
            wall_time=float(summary["wall_time"]), real_time_factor=summary.get("real_time_factor"),
            raw=dict(summary))

    def as_dict(self) -> dict:
        """The summary as the log's JSON object."""
        return dict(self.raw)

    def __getitem__(self, key: str):
        return self.raw[key]

    def get(self, key: str, default=None):
        return self.raw.get(key, default)

    # The rest of a read-only mapping, so that `"resimulable" in summary`, dict(summary) and
    # iteration read the log's JSON as `summary[key]` does.
    def __contains__(self, key) -> bool:
        return key in self.raw

    def __iter__(self):
        return iter(self.raw)

    def keys(self):
        return self.raw.keys()

    def items(self):
        return self.raw.items()

    def values(self):
        return self.raw.values()


def steps_frame(steps, signal_names: tuple[str, ...] = (), state_names: tuple[str, ...] = ()):
    """Every logged field of every step as a pandas DataFrame, one column per number:
    t, X, Xdot, ..., X_ref, ..., flat_X0..4, flat_Z0..4, u_ff_Fz, u_ff_My, u_Fz, u_My,
    thrust_cmd1, thrust_cmd2, thrust1, thrust2, saturated1, saturated2, kappa_plus, the
    controller's signals by name (as signal_<name> where the name is already a column, e.g.
    a signal called X, or starts with state_), and its own states as state_<name>. Needs
    pandas (pip install 'planquad[pandas]')."""
    try:
        import pandas
    except ImportError:
        raise ImportError("to_frame needs pandas: pip install 'planquad[pandas]'") from None
    columns = {"t": steps.t}
    columns.update({name: steps.x[:, i] for i, name in enumerate(STATE_NAMES)})
    columns.update({f"{name}_ref": steps.x_ref[:, i] for i, name in enumerate(STATE_NAMES)})
    for axis in ("X", "Z"):
        flat = getattr(steps, f"flat_{axis}")
        columns.update({f"flat_{axis}{k}": flat[:, k] for k in range(5)})
    for field in ("u_ff", "u"):
        columns.update({f"{field}_Fz": getattr(steps, field)[:, 0], f"{field}_My": getattr(steps, field)[:, 1]})
    for field in ("thrust_cmd", "thrust", "saturated"):
        columns.update({f"{field}{r + 1}": getattr(steps, field)[:, r] for r in range(2)})
    columns["kappa_plus"] = steps.kappa_plus
    if steps.signals is not None:
        for i, name in enumerate(signal_names):     # never over a logged field of the vehicle's
            clash = name in columns or name.startswith("state_")
            columns[f"signal_{name}" if clash else name] = steps.signals[:, i]
    if getattr(steps, "states", None) is not None:
        columns.update({f"state_{name}": steps.states[:, i] for i, name in enumerate(state_names)})
    return pandas.DataFrame({k: np.asarray(v) for k, v in columns.items()})
