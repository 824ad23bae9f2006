"""Terminal text: the tables and reports the commands print. Formatting only, no maths (but the means
of a log's estimator signals that replay prints)."""

from __future__ import annotations

import math
import pathlib

from planquad.logs.provenance import run_metadata
from planquad.printable import printable

def _compiled(summary) -> str:
    """', compiled by numba' for a compiled controller (its identity says so), else ''."""
    controller = summary.get("controller")
    by = controller.get("compiled") if isinstance(controller, dict) else None
    return f", compiled by {clean(str(by))}" if by else ""


def _rides(summary: dict, saturated) -> str:
    """Why an MPC run's saturated count reads 0 (run and replay say it alike), else ''."""
    if summary.get("feedback") == "mpc" and saturated == 0:
        return (" (the MPC never commands past the rotor limits, it rides them, so none count; "
                "docs/controllers.md, \"MPC\")")
    return ""


def format_summary(result) -> str:
    """The terminal table: max |e|, RMS and final error of X, Z, theta; wall time; real-time factor."""
    s = result.summary
    lines = [f"planquad run: {clean(s['scenario'])}  ({s['outcome']}: {s['simulated_time']:.3f} s simulated, "
             f"{s['steps']} steps, {s['integrator']} at {s['timestep'] * 1e3:g} ms, "
             f"feedback {s['feedback']}{_compiled(s)})",
             f"  {'':12}{'max |e|':>12}{'RMS e':>12}{'final e':>12}"]
    for name in ("X", "Z", "theta"):
        e = s["error"][name]
        lines.append(f"  {name + ' [' + e['unit'] + ']':12}{e['max_abs']:12.4g}{e['rms']:12.4g}"
                     f"{e['final']:12.4g}")
    rtf = s["real_time_factor"]
    rides = _rides(s, s['error']['saturated_steps'])
    lines.append(f"  max position error {s['error']['max_position_error']:.4g} m; "
                 f"steps with a saturated rotor: {s['error']['saturated_steps']}{rides}")
    lines.append(f"  wall time {s['wall_time']:.2f} s, real-time factor "
                 f"{rtf:.1f}x" if rtf else f"  wall time {s['wall_time']:.2f} s")
    margin = s.get("lyapunov_margin")
    if margin:
        kappa = margin["kappa_plus_min"]
        value = (f"{kappa:.4g} at t = {margin['at']:.2f} s" if not abs(kappa) < 1e-12 else
                 f"0 (to rounding, {kappa:.1e}: the weights leave a state unweighted, as Bryson's "    # lambda_min(Q + K'RK) = 0
                 f"zero velocity weights do, so eq. 40 certifies no margin)")
        lines.append(f"  Lyapunov margin (eq. 40): min kappa+ {value}")
    controller = s.get("controller")
    if (s.get("law") == "python" and isinstance(controller, dict) and controller.get("type") == "tracking"
            and s.get("feedback") != "mpc" and (controller.get("rate") or controller.get("delay"))):
        why = ("controller.gain: discrete's gains on the commands in flight run in Python"
               if controller.get("gain") == "discrete" else "the native law could not be used here")
        lines.append(f"  flight computer: the Python loop, not the native one ({why}; docs/flight_computer.md, "
                     f"\"The native loop\")")
    mpc = s.get("mpc")
    if isinstance(mpc, dict) and "solves" in mpc:
        lines.append(f"  MPC: {mpc['solves']} solves (horizon {mpc.get('horizon')}), {mpc.get('fallbacks', 0)} "
                     f"fallbacks to the LQR, {'DAQP' if mpc.get('solver') == 'daqp' else 'OSQP'} iterations mean "
                     f"{_number(mpc.get('mean_iterations'))}, "
                     f"max {mpc.get('max_iterations')}; the MPC runs in Python, a QP every control period (the "
                     f"steps between in the flight computer's C loop), which sets the real-time factor "
                     f"(docs/controllers.md, \"MPC\")")
    lines += [f"  warning: {clean(w, 1000)}" for w in s.get("warnings", ())]
    lines.append(f"  log: {clean(str(result.log_path), 1000)}")
    return "\n".join(lines)


def _outcome(summary: dict) -> str:
    """'completed', or 'diverged at 4.95 s' (the time the run stopped)."""
    if summary["outcome"] == "completed":
        return "completed"
    return f"{summary['outcome']} at {summary['steps'] * summary['timestep']:.2f} s"


def format_table(results) -> str:
    width = max([16, *(len(name) + 2 for name, _ in results)])
    header = (f"  {'controller':{width}}{'RMS X':>9}{'RMS Z':>9}{'max X':>9}{'max Z':>9}{'max |e_p|':>10}"
              f"{'peak F':>8}{'sat.':>7}{'min k+':>10}  outcome")
    lines = ["planquad compare (errors in m, thrust in N, k+ = eq. 40's margin; - where eq. 40 does not apply: "
             "a law other than the frozen LQR without integral action)", header]
    for name, result in results:
        s = result.summary
        e = s["error"]
        margin = s.get("lyapunov_margin")
        kappa = f"{'-':>10}" if not margin else (   # 0 to rounding (-6.9e-17) as `run` says it: no margin
            f"{margin['kappa_plus_min']:10.3g}" if not abs(margin['kappa_plus_min']) < 1e-12 else f"{'0':>10}")
        lines.append(f"  {name:{width}}{e['X']['rms']:9.4f}{e['Z']['rms']:9.4f}{e['X']['max_abs']:9.4f}"
                     f"{e['Z']['max_abs']:9.4f}{e['max_position_error']:10.4f}{e['peak_thrust']:8.3f}"
                     f" {e['saturated_steps']:6d}{kappa}  {_outcome(s)}")
    for name, result in results:
        lines += [f"  warning ({name}): {w}" for w in result.summary.get("warnings", ())]
    return "\n".join(lines)


def format_sweep(summary: dict, seconds: float, written: list, *, columns: dict | None = None) -> str:
    """The sweep's result in a few aligned lines (the whole summary is in summary.json); with the
    table's `columns`, the samples that diverged (diverged_line)."""
    flown, n = summary.get("flown", summary["samples"]), summary["samples"]
    rate = summary.get("success_rate")
    lines = [f"planquad sweep: {clean(summary.get('scenario', ''))}  {n} samples, {flown} flown in {seconds:.1f} s "
             f"({summary.get('engine', 'local')})",
             f"  {'success rate':28}" + (f"{rate:.1%} ({round(rate * flown)} of {flown}; success: "
                                          f"{clean(summary.get('success') or 'see summary.json', 400)})"
                                          if rate is not None else "-")]
    for key, label in (("rms_position_error_percentiles", "RMS position error [m]"),
                       ("max_position_error_percentiles", "max position error [m]")):
        q = summary.get(key) or {}
        if q:
            lines.append(f"  {label:28}" + "  ".join(f"{name} {q[name]:<9.4g}" for name in ("p50", "p90", "p99")).rstrip())
    if summary.get("rms_position_error_cvar95") is not None:
        lines.append(f"  {'CVaR 95 % (RMS) [m]':28}{summary['rms_position_error_cvar95']:<10.4g}"
                     f"(mean of the worst 5 % of the successful samples)")
    lines.append(f"  {'saturated samples':28}{summary.get('saturated_samples', 0)}")
    for key in ("lost", "interrupted"):
        if summary.get(key):
            lines.append(f"  {key + ' samples':28}{summary[key]}")
    if columns is not None and (diverged := diverged_line(columns)) is not None:
        lines.append(diverged)
    lines.append("  written: " + ", ".join(str(path) for path in written))
    return "\n".join(lines)


def diverged_line(columns: dict, *, shown: int = 8) -> str | None:
    """The samples that diverged (a sweep's table columns "sample", "status", "diverged_at",
    "reason"), the first one's time and reason, and the two options that look at them; None when
    none did. The table said '95.0% (38 of 40)' and no more."""
    import numpy as np

    diverged = np.flatnonzero(np.asarray(columns["status"]) == "diverged")
    if not len(diverged):
        return None
    samples = [int(columns["sample"][k]) for k in diverged]
    first = diverged[0]
    more = f", ... ({len(samples) - shown} more)" if len(samples) > shown else ""
    listed = ", ".join(map(str, samples[:shown])) + more
    return (f"  {'diverged samples':28}{len(samples)} ({listed}); sample {samples[0]} at t = "
            f"{float(columns['diverged_at'][first]):.4g} s: {clean(str(columns['reason'][first]), 160)}; "
            f"their logs: --logs failures, one alone: --export-sample {samples[0]}")


def _path_end(scenario) -> str | None:
    """Where a finite path (waypoints, rest_to_rest, csv: a `t_end`) ends against the run, which
    speed limits leave to planquad to choose; None for a path without an end."""
    t_end = getattr(scenario.trajectory, "t_end", None)
    if not isinstance(t_end, (int, float)) or isinstance(t_end, bool) or not math.isfinite(t_end):
        return None
    if t_end < scenario.duration:
        return (f"  path: ends at t = {t_end:.4f} s, then holds its last point to {scenario.duration:g} s "
                f"(hold_end)")
    return f"  path: ends at t = {t_end:.4f} s" + (f" (the run stops at {scenario.duration:g} s)"
                                                  if t_end > scenario.duration else "")


def format_report(scenario, report) -> str:
    width = max(30, *(len(f"{e.name} [{e.unit}]") + 2 for e in report.extremes))
    lines = [f"planquad check: {clean(scenario.name)} ({scenario.duration:g} s, nominal model m = "
             f"{scenario.model.mass:g} kg, g = {scenario.model.gravity:g} m/s^2, J = {scenario.model.inertia:g} "
             f"kg m^2, l = {scenario.model.arm:g} m)",
             f"  {'':{width}}{'min':>12}{'at t [s]':>10}{'max':>12}{'at t [s]':>10}"]
    for e in report.extremes:
        lines.append(f"  {e.name + ' [' + e.unit + ']':{width}}{e.low:12.5g}{e.t_low:10.4f}"
                     f"{e.high:12.5g}{e.t_high:10.4f}")
    order = "C-infinity (analytic)" if math.isinf(report.smoothness) else f"C{int(report.smoothness)}"
    needs = ("the drag-aware feedforward needs C6; lag compensation C7"
             if getattr(scenario.controller, "feedforward", None) == "drag_aware" else
             "feedforward needs C4; lag compensation C5")
    lines.append(f"  smoothness: {order} ({needs})")
    if (ends := _path_end(scenario)) is not None:
        lines.append(ends)
    if getattr(report, "period", None) is not None:
        lines.append(f"  periodic: its first {report.period:g} s evaluated (the extremes above), the rest "
                     f"proven to keep every bound")
    if scenario.actuator is not None and scenario.actuator.limited:
        lines.append(f"  rotor limits: [{scenario.actuator.thrust_min:g}, {scenario.actuator.thrust_max:g}] N")
    lines += weights_lines(scenario)
    board = scenario.flight_computer
    if board is not None:
        lines.append("  " + flight_computer_line(scenario))
        if (latency := latency_line(scenario)) is not None:
            lines.append(latency)
    lines.append("  verdict: flyable" if report.flyable else
                 f"  verdict: NOT flyable: {report.violation.message()}")
    return "\n".join(lines)


def retime_advice(scenario, kind: str) -> str | None:
    """A line for `check --retime` when it chose the time-varying re-timing for a plant that is not
    the model the margin is kept on (docs/trajectories.md, "Re-timing": with Case B's model error
    the varying one diverges on 0-0.6 N rotors where the uniform one flies); None otherwise."""
    model, plant = scenario.model, scenario.plant
    if kind != "varying" or plant == model:
        return None
    differs = ", ".join(f"{name} {getattr(plant, name):g} against {getattr(model, name):g}"
                        for name in ("mass", "gravity", "inertia", "arm") if getattr(plant, name) != getattr(model, name))
    if not differs:
        return None
    return (f"  note: the margin is the nominal model's, and the plant is not that model ({differs}): the varying "
            f"re-timing rides the margin along most of the path, leaving the feedback little room; where it "
            f"saturates or diverges, --retime uniform (or a larger --margin) keeps more "
            f"(docs/trajectories.md, \"Re-timing\")")


def weights_lines(scenario) -> list[str]:
    """The LQR weights a run will use (given or Bryson's), and the design's bandwidth against the
    rotor lag; the design warnings."""
    from planquad.experiments.advice import design_bandwidth, design_warnings

    if scenario.controller.type != "tracking" or scenario.feedback != "lqr":
        return [f"  warning: {w}" for w in design_warnings(scenario)]
    w, d = scenario.weights, scenario.derived_weights
    show = lambda values: "[" + ", ".join(f"{v:.4g}" for v in values) + "]"    # noqa: E731
    origin = "given" if d is None else (
        f"Bryson's rule: e_p {d.position_error:.3g} m of a {d.size:.3g} m reference, F_max {d.thrust_margin:.3g} N, "
        f"M_max {d.torque_margin:.3g} N m" + (f", R raised 4x {d.softened} times for the rotors" if d.softened else ""))
    lines = [f"  weights: Q {show(w.Q)}, R {show(w.R)} ({origin})"]
    bandwidth = design_bandwidth(scenario)
    lag = scenario.actuator.time_constant if scenario.actuator is not None else None
    lines.append(f"  design bandwidth (fastest closed-loop pole at hover): {bandwidth:.4g} rad/s"
                 + (f"; rotor lag 1/T1 = {1 / lag:.4g} rad/s" if lag else "; ideal rotors"))
    return lines + [f"  warning: {w}" for w in design_warnings(scenario)]


def latency_line(scenario) -> str | None:
    """For the LQR's continuous design on a flight computer: the phase its delay and zero-order hold
    (half a control period) cost at the design's bandwidth, a number to judge the latency by (the
    check does not fly it: a 0.5 kg vehicle on Bryson's weights, 24.55 rad/s, diverges at 20 ms and
    100 Hz, 0.61 rad, and at 10 ms without its drag, 0.37 rad). None for the discrete design, which
    predicts the delay, and for other laws."""
    from planquad.experiments.advice import design_bandwidth

    c = scenario.controller
    if (scenario.flight_computer is None or c.type != "tracking" or scenario.feedback != "lqr"
            or c.gain == "discrete"):
        return None
    divisor = scenario.flight_computer.divisor
    if c.delay <= 0 and divisor <= 1:      # sensors alone, at the physics rate: no latency to speak of
        return None
    period = scenario.timestep * divisor
    late = c.delay + period / 2
    bandwidth = design_bandwidth(scenario)
    if not late > 0 or not math.isfinite(bandwidth):
        return None
    return (f"  latency: the delay and the hold ({late * 1e3:g} ms with half a control period) cost "
            f"{bandwidth * late:.2g} rad of phase at the design bandwidth, which the {c.gain} design does not "
            f"know; fly it to judge, or gain: discrete, which predicts the delay (docs/flight_computer.md)")


def flight_computer_line(scenario) -> str:
    """What the flight computer runs: rate, latency, design, sensors and estimator, in one line."""
    c, h = scenario.controller, scenario.timestep
    rate = 1.0 / (h * scenario.flight_computer.divisor)
    parts = [f"flight computer: law at {rate:g} Hz ({c.gain} design), command lands {c.delay * 1e3:g} ms late"]
    for name, channel in scenario.sensors.channels().items():
        at = 1.0 / h if channel.rate is None else channel.rate
        parts.append(f"{name} {at:g} Hz sigma {', '.join(f'{v:g}' for v in channel.std)}")
    parts.append("EKF" if scenario.estimator is not None else
                 ("measurements used as they are" if scenario.sensors else "true state"))
    return "; ".join(parts)


def clean(value, limit: int = 200) -> str:
    """Text from a file someone else wrote, safe for a terminal: control characters (escape
    sequences) shown escaped, length bounded (planquad.printable)."""
    return printable(value, limit)


def _number(value, spec: str = ".4g") -> str:
    """A number from a log as `spec` formats it; anything else shown as text."""
    kinds = (int,) if spec == "d" else (int, float)
    if value is None:         # a run that ended before its first step has no final error
        return "-"
    return format(value, spec) if isinstance(value, kinds) and not isinstance(value, bool) else clean(value, 40)


def _ended(summary: dict) -> str:
    """'completed', or 'failed at t = 0.499 s: <reason>' (diverged, interrupted likewise): where
    the run stopped, from the log's own summary (shown through `clean`)."""
    outcome, reason = clean(summary.get("outcome")), summary.get("reason")
    if summary.get("outcome") == "completed":
        return outcome
    at = summary.get("simulated_time")
    when = f" at t = {at:.4g} s" if isinstance(at, (int, float)) and not isinstance(at, bool) else ""
    return f"{outcome}{when}" + (f": {clean(reason, 400)}" if reason else "")


def estimator_line(log) -> str | None:
    """How the flight computer's EKF did, from the log's signals (docs/flight_computer.md, "What is
    logged"): the RMS of x̂ − x for X, Z (m) and θ (rad) and the mean NEES of the six states, which a
    consistent filter holds near 6; None for a log without an estimator. The log is untrusted:
    a signal of another length or non-finite values give no line, not an error."""
    import numpy as np

    names = tuple(getattr(log, "signal_names", ()) or ())
    wanted = ("nees", "estimate_X", "estimate_Z", "estimate_theta")
    if not all(name in names for name in wanted) or log.steps is None or not len(log.steps.t):
        return None
    try:
        x = np.asarray(log.steps.x, dtype=float)
        columns = {name: np.asarray(log.signal(name), dtype=float) for name in wanted}
    except (ValueError, TypeError, IndexError, AttributeError):
        return None
    if x.shape != (len(log.steps.t), 6) or any(column.shape != (len(x),) for column in columns.values()):
        return None
    with np.errstate(all="ignore"):
        rms = [float(np.sqrt(np.nanmean((columns[f"estimate_{name}"] - x[:, i]) ** 2)))
               for name, i in (("X", 0), ("Z", 2), ("theta", 4))]
        nees = columns["nees"][np.isfinite(columns["nees"])]
        mean = float(nees.mean()) if len(nees) else math.nan
    return (f"  estimator: RMS estimate error X {rms[0]:.3g} m, Z {rms[1]:.3g} m, theta {rms[2]:.3g} rad; "
            f"NEES mean {mean:.3g} (a consistent filter's: 6, the six states; docs/flight_computer.md)")


def describe(path: pathlib.Path, log) -> str:
    """What the log holds: steps, time span, the stored summary, attachments, versions. Every
    value from the log is shown through `clean`, whatever its type: a log is untrusted."""
    steps = log.steps
    lines = [f"{clean(str(path))}: {len(steps)} steps"
             + (f", t = {steps.t[0]:.4f} .. {steps.t[-1]:.4f} s" if len(steps) else "")]
    if log.summary is None:
        lines.append("  no summary: the run was cut short (killed or the file truncated); "
                     f"recovered {len(steps)} steps")
    else:
        s = log.summary
        lines.append(f"  outcome: {_ended(s)}, {_number(s.get('steps'), 'd')} steps, "
                     f"law {clean(s.get('law', '?'))}")
        error = s.get("error") if isinstance(s.get("error"), dict) else {}
        for name in ("X", "Z", "theta"):
            e = error.get(name)
            if isinstance(e, dict):
                lines.append(f"  {name:5} max |e| {_number(e.get('max_abs'))}  RMS {_number(e.get('rms'))}  "
                             f"final {_number(e.get('final'))} {clean(e.get('unit', ''), 10)}")
        if "max_position_error" in error:
            saturated = error.get("saturated_steps")
            lines.append(f"  max position error {_number(error['max_position_error'])} m"
                         + (f"; steps with a saturated rotor: {_number(saturated, 'd')}{_rides(s, saturated)}"
                            if isinstance(saturated, int) and not isinstance(saturated, bool) else ""))
        if (filtered := estimator_line(log)) is not None:
            lines.append(filtered)
        warnings = s.get("warnings") if isinstance(s.get("warnings"), list) else []
        lines.extend(f"  warning: {clean(w, 400)}" for w in warnings[:20])    # as `run` printed them
        if len(warnings) > 20:
            lines.append(f"  ... and {len(warnings) - 20} more warnings")
    meta = run_metadata(log)
    lines.append("  metadata: " + ", ".join(f"{clean(k, 40)} {clean(v, 80)}" for k, v in list(meta.items())[:40]))
    lines.append("  attachments: " + ", ".join(f"{clean(k, 80)} ({len(v)} B)"
                                              for k, v in list(log.attachments.items())[:40]))
    return "\n".join(lines)
