"""The drag-aware feedforward against the drag-unaware one, on a plant with rotor drag.

    python bench/bench_drag_ff.py [--scenario scenarios/figure_eight_drag.yaml] [--duration 19]

The closed loop (the scenario's LQR + feedforward, rotors clamped to [thrust_min, thrust_max])
on the planar ODE with RotorPy's rotor drag (planquad.vehicle.drag), integrated by scipy's
DOP853 at rtol 1e-10: the law exactly as the engines fly it (TrackingLaw tables on the
half-step grid, cubic splines between grid points, whose error this prints), the plant
continuous. Also open loop (feedback none): the drag-aware feedforward alone reproduces
the reference; the drag-unaware one drifts away. Prints the errors, their ratio, and the
tabulation time of each law (the per-step law is the same one: only its tables differ).
Asserts nothing (tests/reference/test_inversion_drag.py holds the ratio on a shorter run).
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import time

import numpy as np

from planquad.experiments.assemble import initial_state, law_for
from planquad.scenario.loader import load_resolved
from planquad.vehicle.drag import state_derivative_with_drag
from planquad.vehicle.mixer import input_from_thrust, thrust_from_input

SCENARIO = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "figure_eight_drag.yaml"


def closed_loop(scenario, feedforward: str, *, feedback: str = "lqr", duration: float | None = None,
                rtol: float = 1e-10, drag_scale: float = 1.0, plant: dict | None = None) -> dict:
    """Fly `scenario` with controller.feedforward = feedforward (and feedback) on the drag ODE.

    The plant: the scenario's plant vehicle (with `plant` fields overridden, e.g. {"mass": 0.033})
    with the rotor drag of its `aerodynamics:` block, k_d and k_z times drag_scale (the
    feedforward's belief stays the block's).
    Returns {"t" (n,), "error" (n,) position error in m, "max", "rms", "tabulate_s", "spline"
    (the tables' largest interpolation error at quarter steps, relative)}.
    """
    from scipy.integrate import solve_ivp
    from scipy.interpolate import CubicSpline

    duration = scenario.duration if duration is None else duration
    belief = scenario.controller.drag
    drag = dataclasses.replace(belief, k_d=belief.k_d * drag_scale, k_z=belief.k_z * drag_scale)
    variant = scenario.with_overrides({"controller.feedforward": feedforward, "controller.feedback": feedback,
                                       "duration": duration, **{f"plant.{k}": v for k, v in (plant or {}).items()}})
    law = law_for(variant)
    dt = variant.timestep / 2
    n = int(round(duration / dt)) + 1
    started = time.perf_counter()
    table = law.tabulate(0.0, dt, n, per_step=2)
    tabulate_s = time.perf_counter() - started
    grid = table.t
    x_ref = CubicSpline(grid, table.x_ref)
    u_ff = CubicSpline(grid, table.u_ff)
    gains = CubicSpline(grid, table.K.reshape(n, -1))
    quarter = grid[:-1] + dt / 2
    exact = law.table_at(quarter[:: max(1, len(quarter) // 200)])
    spline = max(np.max(np.abs(u_ff(exact.t) - exact.u_ff)) / np.max(np.abs(table.u_ff)),
                 np.max(np.abs(x_ref(exact.t) - exact.x_ref)) / np.max(np.abs(table.x_ref)))
    plant, arm = variant.plant, variant.model.arm
    actuator = variant.actuator
    low = actuator.thrust_min if actuator is not None else -np.inf
    high = actuator.thrust_max if actuator is not None and actuator.limited else np.inf

    def rhs(t, x):
        u = u_ff(t) - gains(t).reshape(2, -1)[:, :6] @ (x - x_ref(t))
        thrust = np.clip(thrust_from_input(u, arm), low, high)
        return state_derivative_with_drag(x, input_from_thrust(thrust, plant.arm), plant, drag)

    t_eval = np.arange(int(round(duration / variant.timestep)) + 1) * variant.timestep
    sol = solve_ivp(rhs, (0.0, duration), initial_state(variant), method="DOP853", t_eval=t_eval,
                    rtol=rtol, atol=rtol)
    flat = variant.trajectory.flat(sol.t, 0)
    error = np.hypot(sol.y[0] - flat[:, 0, 0], sol.y[2] - flat[:, 1, 0])
    if not sol.success:     # diverged (open loop, drag-unaware): what it reached
        error = np.append(error, np.inf)
    return {"t": sol.t, "error": error, "max": float(np.max(error)),
            "rms": float(np.sqrt(np.mean(error**2))), "tabulate_s": tabulate_s, "spline": float(spline)}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", type=pathlib.Path, default=SCENARIO)
    parser.add_argument("--duration", type=float, default=None, help="s (default: the scenario's)")
    parser.add_argument("--mismatch", action="store_true",
                        help="also fly plants unlike the model: drag x0.8 and x1.25, mass +10 %%")
    args = parser.parse_args(argv)
    scenario = load_resolved(args.scenario)
    if scenario.controller.drag is None:
        raise SystemExit(f"{args.scenario}: expected controller.feedforward: drag_aware with aerodynamics:")
    cases = [("plant = model", "none", 1.0, None), ("plant = model", "lqr", 1.0, None)]
    if args.mismatch:
        mass = scenario.plant.mass * 1.1
        cases += [("plant drag x0.8", "lqr", 0.8, None), ("plant drag x1.25", "lqr", 1.25, None),
                  (f"plant mass {mass:.4g} kg", "lqr", 1.0, {"mass": mass})]
    for label, feedback, scale, plant in cases:
        results = {}
        for feedforward in ("inversion", "drag_aware"):
            results[feedforward] = result = closed_loop(scenario, feedforward, feedback=feedback,
                                                        duration=args.duration, drag_scale=scale, plant=plant)
            print(f"{label:22s} feedback {feedback:4s} feedforward {feedforward:10s}: max position error "
                  f"{result['max']:.4g} m, RMS {result['rms']:.4g} m (tables {result['tabulate_s']:.3g} s, "
                  f"spline error {result['spline']:.2g})")
        unaware, aware = results["inversion"], results["drag_aware"]
        print(f"{label:22s} feedback {feedback:4s} drag-unaware / drag-aware: max {unaware['max'] / aware['max']:.4g}, "
              f"RMS {unaware['rms'] / aware['rms']:.4g}")


if __name__ == "__main__":
    main()
