"""When a run has failed, and the one wording of why: the divergence verdict of every engine.

A step is bad when the state the plant reached is non-finite, its position error
exceeds the scenario's `abort.position_error`, or MuJoCo warned before it. The
engines judge their recorded blocks with `first_bad`; the native sampled step
judges in C the same way (planquad/sim/native/law.c, tested against this).
A reference that turns singular mid-run (only a forced run meets one) is
`singular_point`.
"""

from __future__ import annotations

import numpy as np

from planquad.reference.feasibility import first_violation


def position_error(x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """‖(e_X, e_Z)‖ of states x (..., 6) against x_ref broadcastable to it. Shape (...)."""
    with np.errstate(invalid="ignore"):
        return np.hypot(x[..., 0] - x_ref[..., 0], x[..., 2] - x_ref[..., 2])


def first_bad(x: np.ndarray, x_ref: np.ndarray, bound: float,
              warned: np.ndarray | None = None) -> np.ndarray:
    """Index of each sample's first bad step, or n where there is none.

    x (n, S, 6) the recorded states; x_ref (n, 6) the reference (not the noisy one the
    law saw); warned (n, S) bool: MuJoCo warned before the step, or None. Shape (S,).
    """
    error = position_error(x, x_ref[:, None])
    bad = ~np.isfinite(x).all(axis=2) | ~(error <= bound)
    if warned is not None:
        bad |= warned
    return np.where(bad.any(axis=0), np.argmax(bad, axis=0), len(x))


def format_state(x: np.ndarray) -> str:
    """x (6,) as a message shows it: six significant digits each."""
    return "[" + ", ".join(f"{v:.6g}" for v in x) + "]"


def non_finite_reason(t: float, x: np.ndarray) -> str:
    return f"state became non-finite at t = {t:.4f} s: x = {format_state(x)}"


def too_far_reason(error: float, t: float, bound: float, x: np.ndarray) -> str:
    return (f"position error {error:.6g} m at t = {t:.4f} s exceeds "
            f"abort.position_error = {bound:g} m (x = {format_state(x)})")


def reason(x: np.ndarray, x_ref: np.ndarray, t: float, bound: float, *, warning: str | None = None,
           before: tuple[float, np.ndarray] | None = None) -> str:
    """Why the step at time t with state x (6,), reference x_ref (6,) is bad. `warning`: the
    MuJoCo warning raised before it (if that is the reason); `before`: (t, x) of the last
    good step, named when the state went non-finite."""
    if not np.isfinite(x).all():
        last = f", last finite state x = {format_state(before[1])} at t = {before[0]:.4f} s" if before else ""
        return non_finite_reason(t, x) + last
    if warning is not None:
        return f"{warning} (x = {format_state(x)})"
    return too_far_reason(float(position_error(x, x_ref)), t, bound, x)


def singular_point(table, nominal) -> tuple[int, str] | None:
    """(grid index of the reference's first singular point in a law table, reason), or None.

    table: a planquad.controllers.tracking.LawTable; nominal: the law's Vehicle.
    Only a forced run (run --force) meets one.
    """
    # Cheap test on what the table holds; the full diagnosis only on the failure path.
    regular = ((table.flat[:, 1, 2] + nominal.gravity > 0) & (np.abs(table.x_ref[:, 4]) < np.pi / 2)
               & np.isfinite(table.u_ff).all(axis=1) & np.isfinite(table.x_ref).all(axis=1)
               & np.isfinite(table.K).all(axis=(1, 2)))
    if regular.all():
        return None
    j = int(np.argmax(~regular))
    violation = first_violation(table.t[j:j + 1], table.flat[j:j + 1], nominal, singular_only=True)
    why = violation.message() if violation else f"non-finite feedforward or gain at t = {table.t[j]:.4f} s"
    return j, f"{why} (met mid-run)"
