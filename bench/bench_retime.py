"""Re-timing the shipped references (docs/trajectories.md, "Re-timing").

    python bench/bench_retime.py

For the aggressive figure-eight (rotors limited to 0.6 N; at 0.45 N no re-timing can, the
nominal hover needs 0.5 N a rotor), the same figure-eight with the nominal model equal to
the plant (rotors 0.45 N) and scenarios/unflyable.yaml: the uniform and time-varying
slow-downs with margin 0.1, the worst rotor margins before and after, and each reference
flown by the paper's law under several rotor limits (outcome, max and RMS position error,
saturated steps). Numbers, not times: asserts nothing.
"""

from __future__ import annotations

import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

import planquad  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[1]
LAG = {"time_constant": 0.001, "gain": 0.995}
PLANT_MODEL = {"mass": 0.5, "gravity": 1.05, "inertia": 1.7, "arm": 1.01}


def flights(name, scenarios, limits):
    print(f"\n{name}: flown by the paper's law (outcome, max / RMS position error in m, saturated steps)")
    for label, scenario in scenarios.items():
        cells = []
        for limit in limits:     # "as is": the scenario's own plant; None: the lag, no limit
            actuator = LAG | ({} if limit is None else {"thrust_max": limit})
            flown = planquad.fly(scenario if limit == "as is" else scenario.with_overrides({"plant.actuator": actuator}),
                                 fly_unflyable=True, progress=False, keep_steps=False)
            e = flown.summary.error
            shown = limit if limit == "as is" else "unlimited" if limit is None else f"0-{limit:g} N"
            cells.append(f"{shown}: {flown.summary.outcome} "
                         f"{e.max_position_error:.3g} / {e.rms_position_error:.3g}, {e.saturated_steps}")
        print(f"  {label:9s} " + "; ".join(cells))


def retimed(name, scenario, margin=0.1):
    started = time.perf_counter()
    report = planquad.retime(scenario, margin=margin)
    print(f"\n{name} (margin {margin:g}, {time.perf_counter() - started:.1f} s): before {report.uniform.before}, "
          f"free-fall margin min (Zddot + g)/g {report.uniform.before.lift:.4f}")
    uniform_only = planquad.retime(scenario, margin=margin, uniform=True)
    for timing in (report.uniform, report.varying):
        print(f"  {timing.kind}: {timing.ratio:.4f}x ({timing.span:g} s -> {timing.duration:g} s), after {timing.after}, "
              f"(Zddot + g)/g >= {timing.after.lift:.4f}")
    return {"original": scenario, "uniform": uniform_only.scenario, "varying": report.scenario}


def main():
    eight = planquad.load_scenario(REPO / "scenarios/figure_eight_aggressive.yaml")
    try:
        planquad.retime(eight.with_overrides({"plant.actuator": LAG | {"thrust_max": 0.45}}))
    except planquad.InfeasibleReference as error:
        print(f"figure_eight_aggressive at 0.45 N: {error}")
    fast = retimed("figure_eight_aggressive at 0.6 N", eight.with_overrides({"plant.actuator": LAG | {"thrust_max": 0.6}}))
    flights("figure_eight_aggressive", fast, (None, 100.0, 0.6, 0.45))
    known = retimed("figure_eight_aggressive, model = plant, at 0.45 N",
                    eight.with_overrides({"model": PLANT_MODEL, "plant.actuator": LAG | {"thrust_max": 0.45}}))
    flights("figure_eight_aggressive, model = plant", known, (None, 0.45))
    circle = retimed("unflyable.yaml", planquad.load_scenario(REPO / "scenarios/unflyable.yaml"))
    flights("unflyable.yaml (no feedback, plant = model, ideal rotors)", circle, ("as is",))


if __name__ == "__main__":
    main()
