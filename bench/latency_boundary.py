"""Case B's latency: does the previewed feedforward matter, and where does latency destabilise the
loop with the plant the model and with Case B's plant? (docs/controllers.md, "Control rate and latency")

The continuous design held by the ZOH at 100 Hz (scenarios/case_b_rates.yaml), the true state, 20 s.
One sampled loop flies two plants: Case B's, and the nominal model itself (the same rotor lag, gain 1).
`python bench/latency_boundary.py` prints max position error (m) or the time it diverged, per delay;
with --no-preview also the feedforward taken at t_k instead of at the landing time t_k + D.
"""

import argparse
import dataclasses
import pathlib


from planquad.avionics import flight_computer
from planquad.experiments.assemble import initial_state, law_for, plant_for
from planquad.scenario.loader import load_scenario
from planquad.sim.plant import default_vehicle
from planquad.sim.sampled import SampledLoop

SCENARIO = pathlib.Path(__file__).resolve().parents[1] / "scenarios" / "case_b_rates.yaml"


def fly(delay: float, *, preview: bool = True, rate: float = 100.0) -> list[str]:
    base = load_scenario(SCENARIO, defaults=default_vehicle()).with_overrides(
        {"controller.delay": delay, "controller.rate": rate})
    nominal = dataclasses.replace(base, plant=base.model, actuator=dataclasses.replace(base.actuator, gain=1.0))
    law = law_for(base)
    original = flight_computer.RunningFlightComputer.tabulate
    if not preview:        # the feedforward of t_k, not of the landing time t_k + D
        def tabulate(self, t0, dt, n, *, per_step=1):
            table = self.inner.tabulate(t0, dt, n, per_step=per_step)
            self._landing_u_ff = table.u_ff
            return table
        flight_computer.RunningFlightComputer.tabulate = tabulate
    try:
        loop = SampledLoop([plant_for(s, law, artefacts=False) for s in (base, nominal)], law,
                           initial_state(base), max_position_error=10.0, disturbances=[base.disturbances] * 2)
        loop.run(base.n_steps, lambda block: None)
    finally:
        flight_computer.RunningFlightComputer.tabulate = original
    h = base.timestep
    return [f"diverged at {step * h:.1f} s" if step >= 0 else f"{peak:.4f}"
            for step, peak in zip(loop.diverged_step, loop.stats.max_position)]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--delays", type=float, nargs="+", default=[0.1, 0.12, 0.14, 0.16, 0.18, 0.2, 0.25, 0.3])
    parser.add_argument("--no-preview", action="store_true")
    args = parser.parse_args()
    print("delay (s) | Case B, previewed | plant = model, previewed" + (" | Case B, at t_k | plant = model, at t_k"
                                                                      if args.no_preview else ""))
    for delay in args.delays:
        row = fly(delay)
        if args.no_preview:
            row += fly(delay, preview=False)
        print(f"{delay:g} | " + " | ".join(row), flush=True)


if __name__ == "__main__":
    main()
