"""When a log's bits cannot be matched here: which environment differs, and by how much the
re-simulation deviates.

A log records what its bits depend on (planquad.numerics.environment). Verify on a
machine that differs in any of it (another MuJoCo release, numpy's AVX-512 kernels in
the writer's process) cannot prove the log bit for bit, and says so in one line
naming both environments and how to get the log's; it never calls that a forgery.
`--tolerance` re-simulates anyway and measures the largest deviation per field.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from planquad.errors import NotProvableHere, VerifyFailed
from planquad.numerics import VERSIONED, cpu_level, how_to_pin, pinned
from planquad.sim.records import STEP_FIELDS, StepBlock

# The recorded entries that change a run's bits: the libraries' releases and the kernels.
BIT_KEYS = ("planquad", *VERSIONED, "platform", "numpy_kernels", "openblas", "libc")
NAMES = {"planquad": "planquad", "mujoco": "MuJoCo", "numpy": "numpy", "scipy": "scipy", "python": "Python", "platform": "platform",
         "numpy_kernels": "numpy kernels", "openblas": "OpenBLAS kernels", "libc": "C library"}


@dataclasses.dataclass(frozen=True)
class Change:
    """One recorded entry that differs: its key, the log's value ('' if unrecorded), this one's."""

    key: str
    logged: str
    here: str

    def __str__(self) -> str:
        return f"{NAMES[self.key]} {self.logged or '(not recorded)'} (here {self.here})"


def changes(logged: dict[str, str], here: dict[str, str]) -> list[Change]:
    """The bit-relevant entries of `here` (numerics.environment()) that the log's metadata does
    not share, in BIT_KEYS order. Entries the log does not record count as different."""
    return [Change(key, str(logged.get(key, "")), here[key]) for key in BIT_KEYS
            if str(logged.get(key, "")) != here[key]]


def described(found: list[Change]) -> str:
    """'it was written under MuJoCo 4.0.1 (here 4.1.0), …' for the recorded entries that differ,
    then one clause for those the log does not record (an older planquad's log)."""
    told = [str(change) for change in found if change.logged]
    missing = [NAMES[change.key] for change in found if not change.logged]
    parts = [f"it was written under {', '.join(told)}"] if told else []
    if missing:
        parts.append(f"{'it ' if not told else ''}does not record its {', '.join(missing)} (an older "
                     f"planquad's log)")
    return ", and ".join(parts) or "it was written in this environment"


def how_to_match(found: list[Change], logged: dict[str, str]) -> str:
    """What gets this machine the log's environment, for the entries that can be installed."""
    pins = [f"{change.key}=={change.logged}" for change in found
            if change.key in ("mujoco", "numpy", "scipy") and change.logged]
    advice = [f"pip install {' '.join(pins)}"] if pins else []
    kernels = [change for change in found if change.key in ("numpy_kernels", "openblas")]
    if any(change.logged for change in kernels):
        if pinned(logged):
            advice.append(how_to_pin())
        else:   # numpy was imported before planquad, or PLANQUAD_NUMERICS=native: its kernels unpinned
            where = "here" if logged.get("cpu") == cpu_level() else f"on an {logged.get('cpu', 'x86-64')} CPU"
            advice.append(f"PLANQUAD_NUMERICS=native planquad replay LOG --verify {where} (the log ran numpy's "
                          f"and OpenBLAS's own choice of kernels: numpy was imported before planquad)")
    elif kernels:
        advice.append("the CPU that wrote it (without recorded kernels, the last bits differ between CPUs "
                      "with and without AVX-512)")
    if any(change.key == "planquad" for change in found):
        advice.append("the planquad release that wrote it (a release's numerics may change)")
    if any(change.key in ("python", "platform", "libc") and change.logged for change in found):
        advice.append("the log's Python and platform")
    return "; ".join(advice) or "the log's environment"


def not_provable(path, found: list[Change], logged: dict[str, str], what: str) -> NotProvableHere:
    """The one-line answer for a log whose environment this machine does not have."""
    return NotProvableHere(
        f"{path}: cannot be proved bit for bit here ({what}): {described(found)}. "
        f"To verify it bit for bit: {how_to_match(found, logged)}; or measure how far it reproduces here "
        f"with --verify --tolerance TOL")


def deviations(logged: StepBlock, replayed: StepBlock) -> dict[str, float]:
    """The largest |logged − replayed| of each step field over the steps both hold (inf where
    one side is NaN and the other not; 0 where both are NaN). {field: deviation}."""
    n = min(len(logged), len(replayed))
    found = {}
    for name in STEP_FIELDS:
        a = np.asarray(getattr(logged, name)[:n], dtype=float)
        b = np.asarray(getattr(replayed, name)[:n], dtype=float)
        with np.errstate(invalid="ignore"):
            gap = np.abs(a - b)
        gap = np.where(np.isnan(a) & np.isnan(b), 0.0, np.where(np.isnan(gap), np.inf, gap))
        found[name] = float(gap.max()) if gap.size else 0.0
    for name in ("signals", "states"):      # a user's controller's own columns
        a, b = getattr(logged, name), getattr(replayed, name, None)
        if a is None or b is None or a.shape[1:] != b.shape[1:]:
            continue
        a, b = a[:n], b[:n]
        with np.errstate(invalid="ignore"):
            gap = np.abs(a - b)
        gap = np.where(np.isnan(a) & np.isnan(b), 0.0, np.where(np.isnan(gap), np.inf, gap))
        found[name] = float(gap.max()) if gap.size else 0.0
    return found


def summary_deviations(logged: dict, derived: dict, skip: tuple[str, ...], *,
                       logged_fields_only: bool) -> tuple[float, str | None]:
    """The largest deviation of the summary's numbers, and the first field that differs in
    anything but a number (an outcome, a step count, a name), else None. `logged_fields_only`:
    the fields an older planquad did not write are not asked for."""
    largest, mismatch = 0.0, None

    def walk(a, b, where):
        nonlocal largest, mismatch
        if isinstance(a, dict) and isinstance(b, dict):
            for key in sorted(set(a) | set(b)):
                walk(a.get(key), b.get(key), f"{where}.{key}")
        elif isinstance(a, float) and isinstance(b, (int, float)) and not isinstance(b, bool):
            gap = 0.0 if (math.isnan(a) and math.isnan(b)) else abs(a - b)
            largest = max(largest, math.inf if math.isnan(gap) else gap)
        elif a != b and mismatch is None:
            mismatch = f"{where}: logged {a!r:.60}, re-derived {b!r:.60}"

    for key in sorted(set(logged) | (set() if logged_fields_only else set(derived))):
        if key not in skip:
            walk(logged.get(key), derived.get(key), f"summary.{key}")
    return largest, mismatch


def within(path, tolerance: float, found: list[Change], logged: StepBlock, replayed: StepBlock,
           summary_gap: tuple[float, str | None] | None) -> str:
    """Judge a re-simulation against `tolerance` (absolute, in each field's SI unit): the line
    for one that is within it, else VerifyFailed naming each field beyond it."""
    gaps = deviations(logged, replayed)
    shown = ", ".join(f"{name} {gap:.3g}" for name, gap in gaps.items())
    where = f"({described(found)})"
    problems = [name for name, gap in gaps.items() if not gap <= tolerance]
    if len(logged) != len(replayed):
        problems.append(f"the step count (logged {len(logged)}, re-simulated {len(replayed)})")
    if summary_gap is not None:
        gap, mismatch = summary_gap
        shown += f"; summary numbers {gap:.3g}"
        if not gap <= tolerance:
            problems.append("summary numbers")
        if mismatch:
            problems.append(mismatch)
    if problems:
        raise VerifyFailed(f"{path}: not reproduced within {tolerance:g} {where}: beyond it: "
                           f"{'; '.join(problems)} (largest deviations: {shown})")
    return (f"{path}: reproduced within {tolerance:g} (not bit for bit) {where}: all {len(logged)} logged "
            f"steps, largest deviations: {shown}; its other records (model, /tf, /scene, metadata) are "
            f"not compared within a tolerance")
