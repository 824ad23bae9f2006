"""The `planquad` command: wiring only, no maths.

Heavy modules (mujoco, numpy, the simulation) are imported inside the commands,
so `planquad --help` stays fast.
"""

from __future__ import annotations

import argparse
import pathlib
import signal
import sys

from planquad.errors import Interrupted, NativeUnavailable, PlanquadError
from planquad.printable import printable

ERROR_LIMIT = 2000      # characters of an error's one line


class _Skipped:
    """A command's parser that is not built: takes its arguments and keeps none (_OneCommand)."""

    def add_argument(self, *args, **kwargs) -> "_Skipped":
        return self

    add_mutually_exclusive_group = add_argument_group = set_defaults = add_argument


class _OneCommand:
    """The commands' action building one command's parser, a _Skipped for each other: `planquad
    run ...` parses as the whole tree would without paying its ~90 arguments' construction
    (~5 ms of CPU of a run's start: issue 25, item 3). found: whether that command was added."""

    def __init__(self, commands, name: str):
        self._commands, self._name, self.found = commands, name, False

    def add_parser(self, name: str, **kwargs):
        if name != self._name:
            return _Skipped()
        self.found = True
        return self._commands.add_parser(name, **kwargs)


def _parser(only: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser; only: a word that names the command (the first of the
    arguments) to build that command's parser alone, the whole tree where it names none."""
    parser = argparse.ArgumentParser(
        prog="planquad",
        description="Inversion-based feedforward + time-varying LQR for a planar quadrotor, in MuJoCo.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    if only is not None:
        commands = _OneCommand(commands, only)
    run = commands.add_parser("run", help="simulate a scenario, write its MCAP log, print a summary",
                              description="Simulate SCENARIO (YAML) closed-loop in MuJoCo; log every "
                                          "step to MCAP and print the tracking errors.")
    run.add_argument("scenario", type=pathlib.Path, metavar="SCENARIO")
    run.add_argument("--log", type=pathlib.Path, metavar="PATH",
                     help="MCAP log to write (default: the scenario's `log`, else logs/<name>.mcap)")
    run.add_argument("--force", action="store_true",
                     help="overwrite an existing log (and video), and fly a reference that fails "
                          "the pre-flight check (to see the failure)")
    run.add_argument("--log-encoding", choices=("protobuf", "json"), default="protobuf",
                     help="the log's per-step records: protobuf (planquad.Step and the named topics, default) "
                          "or json (the larger JSON records of logs before 0.7.0, for tools that read it)")
    run.add_argument("--video", type=pathlib.Path, metavar="PATH",
                     help="also render the run to this MP4 (as `planquad render`)")
    _video_options(run, force=False)
    _set_option(run)
    _trust_options(run)
    run.set_defaults(handler=_run)

    render = commands.add_parser("render", help="render a log to an H.264 MP4, headless",
                                 description="Render the vehicle flying from the states stored in "
                                             "LOG (no re-simulation), through EGL.")
    render.add_argument("log", type=pathlib.Path, metavar="LOG")
    render.add_argument("-o", "--output", type=pathlib.Path, required=True, metavar="MP4")
    render.add_argument("--side-by-side", type=pathlib.Path, action="append", metavar="LOG2",
                        help="another log in its own panel beside LOG (repeat for more; up to 4 in all)")
    render.add_argument("--label", action="append", metavar="NAME",
                        help="each panel's label, in order (default: the logs' file names)")
    _video_options(render)
    render.set_defaults(handler=_render)

    plot = commands.add_parser("plot", help="the paper's figures (PNG) from one or more logs",
                               description="Write the paper's Figs. 2-6 for the logs, overlaid on "
                                           "shared axes when several are given.")
    plot.add_argument("logs", type=pathlib.Path, nargs="+", metavar="LOG")
    plot.add_argument("-o", "--output", type=pathlib.Path, required=True, metavar="DIR")
    plot.add_argument("--label", action="append", metavar="NAME",
                      help="legend label of each log, in order (default: scenario names)")
    plot.add_argument("--force", action="store_true", help="overwrite existing figures")
    plot.set_defaults(handler=_plot)

    report = commands.add_parser("report", help="one self-contained HTML page of logs (table, figures, "
                                                "video, scenarios)",
                                 description="Write one HTML page that opens offline: the logs' summary "
                                             "table, the paper's figures, the video if given, and each "
                                             "log's scenario and warnings.")
    report.add_argument("logs", type=pathlib.Path, nargs="+", metavar="LOG")
    report.add_argument("-o", "--output", type=pathlib.Path, required=True, metavar="HTML")
    report.add_argument("--video", type=pathlib.Path, metavar="MP4", help="a video to inline (planquad render)")
    report.add_argument("--label", action="append", metavar="NAME", help="label of each log, in order")
    report.add_argument("--force", action="store_true", help="overwrite an existing page")
    report.set_defaults(handler=_report)

    check = commands.add_parser("check", help="pre-flight report: is the reference flyable, by what margin",
                                description="For the reference and the nominal model, without "
                                            "simulating: extremes of rotor thrust, theta, thetadot, "
                                            "thrust rate and the free-fall margin, with their times, "
                                            "and a verdict (exit 0 flyable, 1 not).")
    check.add_argument("scenario", type=pathlib.Path, metavar="SCENARIO")
    check.add_argument("--plot", type=pathlib.Path, metavar="PNG", help="draw the margins over time")
    check.add_argument("--force", action="store_true", help="overwrite an existing PNG (or -o file)")
    check.add_argument("--retime", nargs="?", const="varying", choices=("varying", "uniform"), metavar="KIND",
                       help="slow the reference down until its feedforward keeps the rotor limits with "
                            "--margin: varying (default: a speed along the path shaped by SLSQP) or uniform "
                            "(docs/trajectories.md, Re-timing)")
    check.add_argument("-o", "--output", type=pathlib.Path, metavar="YAML",
                       help="with --retime, write the re-timed scenario here")
    check.add_argument("--margin", type=float, default=0.1,
                       help="with --retime, the fraction of the rotor range kept from each limit (default 0.1)")
    _set_option(check)
    _trust_options(check)
    check.set_defaults(handler=_check)

    compare = commands.add_parser("compare", help="several controllers on the same plant and reference",
                                  description="Fly SCENARIO with each controller, print one table, "
                                              "write each log and overlaid figures into DIR.")
    compare.add_argument("scenario", type=pathlib.Path, metavar="SCENARIO")
    compare.add_argument("--controllers", default="paper,ff_only,hover_lqr,finite_horizon",
                         help="comma-separated presets (paper, ff_only, hover_lqr, finite_horizon, "
                              "lag_compensated, integral, adaptive, mpc; default: the first four) or your "
                              "controllers' factories, package.module:name (docs/api.md; a factory "
                              "named here is trusted)")
    compare.add_argument("-o", "--output", type=pathlib.Path, required=True, metavar="DIR")
    compare.add_argument("--force", action="store_true", help="overwrite existing logs and figures")
    _set_option(compare)
    _trust_options(compare)
    compare.set_defaults(handler=_compare)

    sweep = commands.add_parser("sweep", help="Monte Carlo or grid sweep of uncertain plants",
                                description="Fly the scenario's controller on every sample of its "
                                            "`sweep:` block (mujoco.batch, the law sampled at each "
                                            "step); write results.csv/.parquet, summary.json, a "
                                            "histogram and, for a 2-field grid, a heatmap.")
    sweep.add_argument("scenario", type=pathlib.Path, metavar="SCENARIO")
    sweep.add_argument("--samples", type=int, help="override sweep.samples")
    sweep.add_argument("--seed", type=int, help="override sweep.seed")
    sweep.add_argument("-o", "--output", type=pathlib.Path, required=True, metavar="DIR")
    sweep.add_argument("--force", action="store_true", help="overwrite existing outputs")
    sweep.add_argument("--resume", action="store_true",
                       help="go on from the checkpoint an interrupted sweep left in DIR, to the table an "
                            "uninterrupted one gives")
    sweep.add_argument("--verify", action="store_true",
                       help="re-simulate the rows of the sweep in DIR and check results.csv/.parquet bit for "
                            "bit (and summary.json against them); writes nothing")
    sweep.add_argument("--verify-rows", type=int, metavar="N",
                       help="with --verify: only N rows chosen at random (the seed is printed)")
    sweep.add_argument("--verify-seed", type=int, metavar="S",
                       help="with --verify-rows: the seed that chooses the rows (default: a fresh one)")
    sweep.add_argument("--export-sample", type=int, metavar="K",
                       help="write sample K's scenario to DIR/sample-K.yaml (planquad run reproduces "
                            "its row) and stop")
    sweep.add_argument("--logs", choices=("none", "failures", "all"), default="none",
                       help="also re-run these samples alone into DIR/logs/sample-K.mcap (default none)")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="run the shards on a Dask LocalCluster of N processes started here")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the shards on the Dask cluster at ADDRESS (tcp://host:8786)")
    sweep.add_argument("--shard-size", type=int, default=None, metavar="N",
                       help="samples per shard (default 500)")
    sweep.add_argument("--threads", type=int, default=2, metavar="N",
                       help="batch threads without a cluster (default 2)")
    sweep.add_argument("--engine", choices=("batch", "mjx"), default="batch",
                       help="batch: mujoco.batch on native threads, rows bit for bit (default); mjx: MuJoCo "
                            "MJX on JAX's first device (pip install 'planquad[mjx]'; the built-in law only, "
                            "rows within docs/sweeps.md's tolerance of batch's)")
    _set_option(sweep)
    _trust_options(sweep)
    sweep.set_defaults(handler=_sweep)

    replay = commands.add_parser("replay", help="describe a log; --verify re-simulates it bit for bit",
                                 description="Print the stored summary, what LOG holds and the code "
                                             "its scenario names. With --verify, re-simulate from the "
                                             "log's own attachments and check every logged step bit "
                                             "for bit (a log naming code needs --trust or --trust-code).")
    replay.add_argument("log", type=pathlib.Path, metavar="LOG")
    replay.add_argument("--verify", action="store_true")
    replay.add_argument("--tolerance", type=float, metavar="TOL",
                        help="with --verify: where the bits cannot match (another MuJoCo or numpy, other CPU "
                             "kernels), re-simulate anyway and pass if every field is within TOL (absolute, "
                             "SI units), printing the largest deviation of each")
    _trust_options(replay)
    replay.set_defaults(handler=_replay)
    if only is not None and not commands.found:
        return _parser()            # no command's name: the whole tree's parser says so
    return parser


def _module_name(text: str) -> str:
    from planquad.factories import is_module_name

    if not is_module_name(text):
        raise argparse.ArgumentTypeError(f"expected a module name like my_pkg.laws, got {text!r}")
    return text


def _trust_options(parser: argparse.ArgumentParser) -> None:
    """The consent to import code the files name (docs/api.md, "Trust"): none without these."""
    parser.add_argument("--trust", action="append", type=_module_name, default=[], metavar="MODULE",
                        help="import MODULE (and its submodules) where the file names it as a factory "
                             "(repeat for more; also PLANQUAD_TRUSTED_MODULES, ~/.config/planquad/"
                             "trusted-modules)")
    parser.add_argument("--trust-code", action="store_true",
                        help="import every module the file names, for this command only")
    parser.add_argument("--allow-files", action="append", type=pathlib.Path, default=[], metavar="DIR",
                        help="let the scenario read files (a CSV, a model_file) in DIR and below, besides its "
                             "own folder (repeat for more; a log's scenario reads only what the log carries)")


def _set_option(parser: argparse.ArgumentParser) -> None:
    """--set PATH=VALUE: a field of the scenario changed for this command (docs/scenarios.md)."""
    parser.add_argument("--set", action="append", default=[], metavar="PATH=VALUE", dest="overrides",
                        help="set a scenario field for this command, by the path sweeps use "
                             "(controller.Q[2]=5, trajectory.period=8, plant.mass=1.2; VALUE is YAML); "
                             "repeat for more; the log attaches the scenario as flown")


def _scenario(args: argparse.Namespace):
    """The command's scenario: SCENARIO read with the command's consent, then its --set fields."""
    from planquad.scenario.loader import load_resolved
    from planquad.scenario.overrides import parsed_settings

    overrides = parsed_settings(args.overrides)      # a malformed --set before the file is read
    scenario = load_resolved(args.scenario, trust=_trust(args))
    if not overrides:
        return scenario
    from planquad.errors import ScenarioError

    try:
        # One comment line whatever the file's name or the settings hold (a newline in either
        # would put YAML of its own into the text the log attaches): escaped by `printable`.
        return scenario.with_overrides(overrides, header="# " + printable(
            f"{scenario.source}, with " + " ".join(f"--set {a}" for a in args.overrides), None) + "\n")
    except ScenarioError as error:
        raise ScenarioError(f"--set: {error}") from None


def _trust(args: argparse.Namespace):
    from planquad.factories import Trust

    return Trust.given(args.trust_code, args.trust, getattr(args, "allow_files", ()))


def _video_options(parser: argparse.ArgumentParser, *, force: bool = True) -> None:
    """Size, rate and range of a video; `force` adds --force (run has its own)."""
    parser.add_argument("--width", type=int, default=640,
                        help="pixels of the whole frame (default 640); --side-by-side splits it among "
                             "the panels")
    parser.add_argument("--height", type=int, default=480, help="pixels (default 480)")
    parser.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    parser.add_argument("--start", type=float, metavar="T", help="first time to show, s")
    parser.add_argument("--end", type=float, metavar="T", help="last time to show, s")
    parser.add_argument("--no-progress", action="store_true",
                        help="no progress bar (it shows only where stderr is a terminal, or with PLANQUAD_PROGRESS=1)")
    if force:
        parser.add_argument("--force", action="store_true", help="overwrite an existing video")


def _render_video(log: pathlib.Path, output: pathlib.Path, args: argparse.Namespace) -> None:
    from planquad.viz.video import render_log   # sets MUJOCO_GL before mujoco is imported

    result = render_log(log, output, width=args.width, height=args.height, fps=args.fps,
                        t_start=args.start, t_end=args.end, force=args.force,
                        progress=False if args.no_progress else None, side_by_side=getattr(args, "side_by_side", None) or (),
                        labels=getattr(args, "label", None))
    print(f"video: {output} ({result.frames} frames, {result.video_seconds:.2f} s at {args.fps:g} fps; "
          f"rendered at {result.frames_per_second:.1f} frames/s of wall time)")


def _render(args: argparse.Namespace) -> int:
    _render_video(args.log, args.output, args)
    return 0


def _plot(args: argparse.Namespace) -> int:
    from planquad.viz.figures import plot_logs

    result = plot_logs(args.logs, args.output, force=args.force, labels=args.label)
    for note in result.notes:
        print(f"planquad: {note}", file=sys.stderr)
    for path in result.written:
        print(path)
    return 0


def _report(args: argparse.Namespace) -> int:
    from planquad.viz.report import write_report

    if args.video is not None and not args.video.exists():   # what is there is checked before it is read
        from planquad.errors import OutputError
        raise OutputError(f"{args.video}: no such video (make one with planquad render LOG -o {args.video})")
    print(write_report(args.logs, args.output, labels=args.label, video=args.video, force=args.force))
    return 0


def _check(args: argparse.Namespace) -> int:
    from planquad.cli.text import format_report
    from planquad.errors import OutputError
    from planquad.experiments.run import check

    if args.output is not None and args.retime is None:
        from planquad.errors import ScenarioError
        raise ScenarioError("-o/--output: writes the re-timed scenario: add --retime")
    if args.retime is not None and args.output is not None:
        _retime_output_refused(args)      # before the pre-flight check and the search
    scenario = _scenario(args)
    report = check(scenario)
    print(format_report(scenario, report))
    if args.plot is not None:
        if args.plot.exists() and not args.force:
            raise OutputError(f"{args.plot}: exists; pass --force to overwrite it")
        from planquad.viz.preflight import plot_margins

        plot_margins(scenario, args.plot, report.violation)
        print(f"margins: {args.plot}")
    if args.retime is not None:       # exit 0: re-timed (or nothing to re-time), 1: none can
        return _retime(args, scenario)
    return 0 if report.flyable else 1


def _retime_output_refused(args: argparse.Namespace) -> None:
    """check --retime -o OUT refused before any work: an existing file without --force, anything
    but a regular file (a folder, a device) even with it, a missing folder."""
    from planquad.errors import OutputError

    out = args.output
    if (out.exists() or out.is_symlink()) and not args.force:
        raise OutputError(f"{out}: exists; pass --force to overwrite it")
    if out.exists() and not out.is_file():
        raise OutputError(f"{out}: exists and is not a regular file (a folder?); pass -o a file name, "
                          f"e.g. {out / 'retimed.yaml'}")
    if not out.parent.is_dir():
        raise OutputError(f"{out}: folder {out.parent} does not exist; create it first")


def _retime(args: argparse.Namespace, scenario) -> int:
    from planquad.experiments.retiming import retime

    found = retime(scenario, margin=args.margin, uniform=args.retime == "uniform")
    if not found.needed:
        print(f"retime: already keeps the margin {args.margin:g} (worst rotor margin {found.uniform.before}); "
              f"nothing to re-time" + (f", {args.output} not written" if args.output is not None else ""))
        return 0
    print(f"retime (margin {args.margin:g} of the rotor range): worst rotor margin before {found.uniform.before}")
    for kind, timing in (("uniform", found.uniform), ("varying", found.varying)):
        if timing is not None and timing.kind == kind:
            print(f"  {kind}: {timing.ratio:.4f}x the duration ({timing.span:g} s -> {timing.duration:g} s), "
                  f"worst rotor margin {timing.after}")
        elif kind == "varying" and timing is not None:
            print("  varying: no shorter than uniform; uniform kept")
    from planquad.cli.text import retime_advice

    if (advice := retime_advice(scenario, found.chosen.kind)) is not None:
        print(advice)
    if args.output is not None:
        print(f"re-timed scenario ({found.chosen.kind}): {found.write(args.output, force=args.force)}")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from planquad.cli.text import format_table
    from planquad.experiments.compare import compare
    from planquad.experiments.run import check
    from planquad.viz.figures import plot_logs

    names = [n.strip() for n in args.controllers.split(",") if n.strip()]
    scenario = _scenario(args)
    results = compare(scenario, names, args.output, force=args.force)
    print(format_table(results))
    report = check(scenario)                 # compare flies every controller past the check, as run --force
    if not report.flyable:
        print(f"  warning: every controller flew past the pre-flight check, which refuses this reference: "
              f"{report.violation.message()} (planquad check shows the margins)")
    print(_throughput(result for _, result in results))
    last = results[-1][1].outcome
    if last.status == "interrupted" or len(results) < len(names):
        # stopped by a signal (in a run, or in its last block): no figures of a partial comparison
        from planquad.experiments import signals

        signum = signals.received() or signal.SIGINT
        reason = last.reason if last.status == "interrupted" else f"interrupted by {signal.Signals(signum).name}"
        print(f"planquad: compare {reason}; {len(results)} of {len(names)} controllers flown", file=sys.stderr)
        return last.exit_code if last.status == "interrupted" else 128 + signum
    plots = plot_logs([r.log_path for _, r in results], args.output / "figures", force=args.force,
                      labels=[name for name, _ in results])
    print(f"figures: {args.output / 'figures'} ({len(plots.written)} overlays)")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    import dataclasses
    import math
    import time

    from planquad.cli.text import format_sweep

    from planquad.errors import InfeasibleReference, OutputError, ScenarioError, SweepFailed
    from planquad.experiments.cluster import open_client
    from planquad.experiments.run import check, lyapunov_margin
    from planquad.experiments.signals import stop_on_signals
    from planquad.experiments.sweep import SHARD_SIZE, run_sweep, sample_files, sample_yaml, sweep_inputs
    from planquad.experiments.sweep_evidence import load_checkpoint
    from planquad.files import made_folder, written_atomically
    from planquad.experiments.sweep_outputs import (CHECKPOINT, check_outputs, write_checkpoint, write_sample_logs,
                                                     write_tables)
    from planquad.scenario.cost import sweep_problem
    from planquad.scenario.sweep_spec import SweepSpec
    from planquad.viz.sweep_figures import write_figures

    started = time.perf_counter()
    scenario = _scenario(args)
    if scenario.sweep is None:
        raise ScenarioError(f"{args.scenario}: no `sweep:` block (see docs/sweeps.md), nor one given by "
                            f"--set 'sweep={{samples: 100, vary: {{plant.mass: {{uniform: [0.4, 0.6]}}}}}}'; a sweep "
                            f"made with --set edits verifies, resumes and exports its samples with the same --set")
    overrides = {k: v for k, v in (("samples", args.samples), ("seed", args.seed)) if v is not None}
    if overrides and scenario.sweep.grid:
        raise ScenarioError(f"--{next(iter(overrides))}: {args.scenario}'s sweep is a grid (every "
                            f"combination, no draws); use it with a `samples`/`vary` sweep")
    spec = SweepSpec(**{**dataclasses.asdict(scenario.sweep), **overrides})
    if args.shard_size is not None and args.shard_size < 1:
        raise ScenarioError(f"--shard-size {args.shard_size}: expected 1 or more")
    count = spec.samples if spec.vary else math.prod(len(values) for _, values in spec.grid)
    too_much = sweep_problem(scenario, min(args.shard_size or SHARD_SIZE, count))
    if too_much:     # every sample of a shard holds its own series: counted before any work
        raise ScenarioError(f"{args.scenario}: {too_much}")
    if args.engine == "mjx":
        from planquad.experiments.sweep_mjx import refuse_unsupported

        _refuse_mjx_options(args)
        refuse_unsupported(scenario)       # in one line, before any work and before JAX is imported
    if args.verify or args.verify_rows is not None or args.verify_seed is not None:
        return _verify_sweep(args, scenario, spec)
    if args.export_sample is not None:
        values = spec.draw()
        if not 0 <= args.export_sample < len(values):
            raise ScenarioError(f"--export-sample {args.export_sample}: the sweep has samples "
                                f"0..{len(values) - 1}")
        path = args.output / f"sample-{args.export_sample}.yaml"
        if (path.exists() or path.is_symlink()) and not args.force:
            raise OutputError(f"{path}: exists; pass --force to overwrite it")
        made_folder(args.output)
        # The files it names are copied beside it: a scenario reads its own folder and below only.
        files = f"sample-{args.export_sample}-files"
        text = sample_yaml(scenario, spec.fields, values[args.export_sample], args.export_sample, files=files)
        for name, data in sample_files(scenario, files).items():
            made_folder((args.output / name).parent, own=True)
            with written_atomically(args.output / name) as partial:
                partial.write_bytes(data)
        with written_atomically(path) as partial:      # never through a link planted there
            partial.write_text(text)
        print(f"{path}\nrun it alone: planquad run {path}")
        return 0
    report = check(scenario)
    if not report.flyable:
        raise InfeasibleReference(report.violation.message() + " (planquad check shows the margins)")
    targets = check_outputs(args.output, spec, force=args.force or args.resume)
    resume = None
    if args.resume:      # evidence: checked, and a few of its rows re-simulated, before going on
        resume, checked = load_checkpoint(args.output, scenario, spec, shard_size=args.shard_size or SHARD_SIZE,
                                          nthread=args.threads)
        print(f"planquad: resume: {args.output / CHECKPOINT}: {checked}", file=sys.stderr)
    inputs = sweep_inputs(scenario)      # what the table is made from, for the summary
    if args.engine == "mjx":
        return _sweep_mjx(args, scenario, spec, targets, inputs, started)
    with stop_on_signals() as stop, open_client(scheduler=args.scheduler, workers=args.workers,
                                                 stop=stop) as client:
        # A signal stops the sweep between blocks; what finished is written all the same.
        result = run_sweep(scenario, spec, client=client, shard_size=args.shard_size or SHARD_SIZE,
                           nthread=args.threads, progress=None, stop=stop, resume=resume)
    extra = {"scenario": scenario.name, "fields": spec.fields, "seed": spec.seed,
             "grid": bool(spec.grid), "engine": args.scheduler or (f"LocalCluster({args.workers})"
                                                                if args.workers else "local"),
             "sampling": "step", "inputs": inputs,
             # The law is designed on the nominal model, so its margin is every sample's.
             "lyapunov_margin": lyapunov_margin(scenario, scenario.duration)}
    mark = tuple(_scenario_value(scenario, field) for field, _ in spec.grid) if len(spec.grid) == 2 else None
    mark = None if mark is None or None in mark else mark
    written = list(write_tables(result, spec, args.output, extra=extra, force=args.force or args.resume))
    written += list(write_figures(result, spec, targets[3:], mark=mark))
    if args.logs != "none" and not stop():     # a signal in the last block: no more runs
        logs = write_sample_logs(scenario, result, args.logs, args.output, force=args.force)
        written.append(f"{len(logs)} sample logs in {args.output / 'logs'}")
    print(format_sweep({**result.summary(), **extra}, time.perf_counter() - started, written,
                       columns=result.columns))
    if result.throughput is not None:
        print(f"  {result.throughput.line()}")
    if result.checkpoint is not None:
        path = write_checkpoint(result.checkpoint, args.output)
        print(f"planquad: sweep interrupted{f' by {stop.name}' if stop() else ''}: "
              f"{result.summary()['interrupted']} samples not finished (status 'interrupted'); the table "
              f"holds the others; {path} resumes it: {_resume_command(args)}",
              file=sys.stderr)
        return stop.exit_code if stop() else 130
    (args.output / CHECKPOINT).unlink(missing_ok=True)      # a finished sweep needs none
    if result.lost:
        raise SweepFailed(f"{len(result.lost)} shard(s) lost, their rows have status 'lost': "
                          + "; ".join(result.lost))
    return 0


def _resume_command(args: argparse.Namespace) -> str:
    """The command that resumes this sweep: its scenario, output and every option that shapes the
    checkpoint's sweep (--samples, --seed, --shard-size, --set) or lets it load (--trust, --allow-files);
    without them --resume refuses the checkpoint as another sweep's."""
    import shlex

    words = ["planquad", "sweep", str(args.scenario), "-o", str(args.output)]
    shaping = (("--samples", args.samples), ("--seed", args.seed), ("--shard-size", args.shard_size))
    for option, value in shaping:
        if value is not None:
            words += [option, str(value)]
    for override in args.overrides:
        words += ["--set", override]
    for module in args.trust:
        words += ["--trust", module]
    words += ["--trust-code"] if args.trust_code else []
    for folder in args.allow_files:
        words += ["--allow-files", str(folder)]
    return shlex.join(words + ["--resume"])


def _refuse_mjx_options(args: argparse.Namespace) -> None:
    """--engine mjx with an option only the Batch engine has: refused in one line (exit 2)."""
    from planquad.errors import ScenarioError

    shards = "each group is one batch on JAX's device, not cut into shards"
    for option, given, why in (
            ("--verify", args.verify or args.verify_rows is not None or args.verify_seed is not None,
             "its rows are not bit-exact evidence"),
            ("--resume", args.resume, "it keeps no checkpoint: an interrupted MJX sweep writes its finished groups"),
            ("--workers", args.workers is not None, shards),
            ("--scheduler", args.scheduler is not None, shards),
            ("--shard-size", args.shard_size is not None, shards),
            ("--logs", args.logs != "none", "it writes no run logs")):
        if given:
            raise ScenarioError(f"{option} is not supported with --engine mjx ({why}); use the default "
                                f"engine (--engine batch)")


def _sweep_mjx(args: argparse.Namespace, scenario, spec, targets, inputs, started: float) -> int:
    """sweep --engine mjx: the table, summary and figures of the sweep flown by MJX."""
    import os
    import time

    from planquad.cli.text import format_sweep
    from planquad.experiments.run import lyapunov_margin
    from planquad.experiments.signals import stop_on_signals
    from planquad.experiments.sweep_mjx import run_sweep_mjx
    from planquad.experiments.sweep_outputs import CHECKPOINT, write_tables
    from planquad.viz.sweep_figures import write_figures

    # XLA compiles the first block before any plant flies, minutes with no output: say so first,
    # once JAX is there (without the extra, its one-line refusal alone).
    import planquad.sim.mjx_batch  # noqa: F401
    cached = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    print("planquad sweep: --engine mjx: XLA compiles the first block for JAX's device before anything flies "
          "(once per process; 40-150 s on a 2-core CPU, counted in the throughput line); "
          + (f"compilations are cached in {printable(cached)}" if cached else
             "JAX_COMPILATION_CACHE_DIR=DIR keeps them across runs"), file=sys.stderr, flush=True)
    with stop_on_signals() as stop:
        result = run_sweep_mjx(scenario, spec, progress=None, stop=stop)
    from planquad.sim.mjx_batch import device

    extra = {"scenario": scenario.name, "fields": spec.fields, "seed": spec.seed, "grid": bool(spec.grid),
             "engine": f"mjx ({device()})", "sampling": "step", "inputs": inputs,
             "lyapunov_margin": lyapunov_margin(scenario, scenario.duration)}
    mark = tuple(_scenario_value(scenario, field) for field, _ in spec.grid) if len(spec.grid) == 2 else None
    mark = None if mark is None or None in mark else mark
    written = list(write_tables(result, spec, args.output, extra=extra, force=args.force))
    written += list(write_figures(result, spec, targets[3:], mark=mark))
    print(format_sweep({**result.summary(), **extra}, time.perf_counter() - started, written))
    if result.throughput is not None:
        print(f"  {result.throughput.line()}")
    if stop():
        print(f"planquad: sweep interrupted by {stop.name}: {result.summary()['interrupted']} samples not "
              f"finished (status 'interrupted'); an MJX sweep has no checkpoint: run it again",
              file=sys.stderr)
        return stop.exit_code
    (args.output / CHECKPOINT).unlink(missing_ok=True)      # the table is this sweep's now
    return 0


def _verify_sweep(args: argparse.Namespace, scenario, spec) -> int:
    """sweep --verify: DIR's tables re-simulated, all rows or a seeded random few."""
    import dataclasses
    import secrets

    from planquad.errors import ScenarioError
    from planquad.experiments.sweep_evidence import choose_rows, recorded_draws, verify_tables

    if not args.verify:
        raise ScenarioError("--verify-rows and --verify-seed go with --verify")
    if args.resume or args.export_sample is not None or args.logs != "none" or args.workers or args.scheduler:
        raise ScenarioError("--verify checks the sweep DIR holds, here, and writes nothing: use it without "
                            "--resume, --export-sample, --logs, --workers and --scheduler")
    if args.verify_seed is not None and args.verify_rows is None:
        raise ScenarioError("--verify-seed chooses the rows of --verify-rows N: pass both")
    recorded = recorded_draws(args.output) if spec.vary and (args.samples is None or args.seed is None) else None
    if recorded is not None:     # the draws the table was made with, unless given on the command line
        samples, seed = recorded
        if args.samples is None:
            spec = dataclasses.replace(spec, samples=samples)
        if args.seed is None and seed is not None:     # a summary written from Python may hold no seed
            spec = dataclasses.replace(spec, seed=seed)
    rows = None
    if args.verify_rows is not None:
        if args.verify_rows < 1:
            raise ScenarioError(f"--verify-rows {args.verify_rows}: expected 1 or more")
        if args.verify_seed is not None and args.verify_seed < 0:     # numpy's ValueError otherwise
            raise ScenarioError(f"--verify-seed {args.verify_seed}: expected a whole number >= 0")
        seed = args.verify_seed if args.verify_seed is not None else secrets.randbelow(2**31)
        total = len(spec.draw())
        rows = choose_rows(total, args.verify_rows, seed)
        shown = ", ".join(map(str, rows[:20])) + (", ..." if len(rows) > 20 else "")
        print(f"rows chosen at random with --verify-seed {seed}: {len(rows)} of {total}: {shown}", flush=True)
    print(verify_tables(args.output, scenario, spec, rows=rows, nthread=args.threads, progress=None))
    return 0


def _scenario_value(scenario, field: str) -> float | None:
    """The scenario's own value of a sweep field (plant.mass → scenario.plant.mass; another field,
    duration or initial_state[0], as its text gives it), or None. (A field of one name, a
    top-level one, was an IndexError after the sweep had flown.)"""
    names = field.split(".")
    owner = {"plant": scenario.plant, "actuator": scenario.actuator}.get(names[-2]) if len(names) > 1 else None
    value = getattr(owner, names[-1], None) if owner is not None else None
    if value is None:
        from planquad.scenario.overrides import document, parse_path

        value = document(scenario)
        for key in parse_path(field):
            ok = isinstance(value, dict) and key in value if isinstance(key, str) else \
                isinstance(value, list) and key < len(value)
            value = value[key] if ok else None
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _replay(args: argparse.Namespace) -> int:
    from planquad.cli.text import describe
    from planquad.errors import LogError
    from planquad.experiments.replay import verify
    from planquad.logs.reader import open_log

    if args.tolerance is not None and not (args.verify and args.tolerance >= 0 and args.tolerance < float("inf")):
        raise LogError("--tolerance: expected a finite number >= 0 with --verify, got "
                       f"{args.tolerance!r}{'' if args.verify else ' without --verify'}")
    log = open_log(args.log)
    print(describe(args.log, log))
    for line in _named_code(log):
        print(line)
    if args.verify:
        print(verify(args.log, log, tolerance=args.tolerance, trust=_trust(args), progress=None))
    return 0


def _named_code(log) -> list[str]:
    """A line for each factory the log's scenario names: what --verify would import, with consent."""
    from planquad.cli.text import clean
    from planquad.experiments.assemble import code_named_by, objects_recorded_by

    lines = [f"  object: {clean(reason, 300)}: --verify cannot re-simulate it from the file"
             for reason in objects_recorded_by(log)]
    for code in code_named_by(log):
        digest = f", source sha256 {code.source_sha256[:12]}…" if code.source_sha256 else ""
        module = clean(code.module or "?", 120)
        lines.append(f"  code: {code.field} {clean(repr(code.path), 160)} (module {module}{digest}); "
                     f"--verify imports it only with --trust {module} (or --trust-code)")
    return lines


_COMMAND = [False, None]     # main() runs as the process's command (argv from sys.argv); which command


def mujoco_without_gl() -> None:
    """Import MuJoCo without its OpenGL backend, for a command that renders nothing, where
    planquad (not the user) chose the backend and the process is the command itself (a
    `planquad run` without --video): EGL's libraries cost ~0.1 s of a run's start.
    MUJOCO_GL is restored for child processes; this process then cannot render."""
    import os

    from planquad import numerics

    if ("mujoco" in sys.modules or not numerics.gl_chosen_here or os.environ.get("MUJOCO_GL") != "egl"
            or not _COMMAND[0]):      # main() called from Python: that process may render afterwards
        return
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco  # noqa: F401  (reads MUJOCO_GL once, here)
    finally:
        os.environ["MUJOCO_GL"] = "egl"


def _run(args: argparse.Namespace) -> int:
    if args.video is not None:
        from planquad.viz.video import check_output   # MUJOCO_GL is set before mujoco loads
        check_output(args.video, args.force)          # a wrong name or folder before the flight
    else:
        mujoco_without_gl()
    import time

    from planquad.cli.text import format_summary
    from planquad.experiments.run import run_loaded

    modules_loaded()
    started = time.perf_counter()        # the wall time runs from reading the scenario
    scenario = _scenario(args)
    if args.log is None and not any(a.partition("=")[0].strip() == "log" for a in args.overrides):
        _confined_log(scenario)          # where the file, not the user, says to write
    refused = None
    if args.force:                       # --force also overwrites: say whether it flies past the check too
        from planquad.experiments.run import check

        report = check(scenario)
        refused = None if report.flyable else report.violation.message()
    result = run_loaded(scenario, log_path=args.log, overwrite=args.force, fly_unflyable=args.force,
                        started=started, log_encoding=args.log_encoding)
    print(format_summary(result))
    if refused is not None:
        print(f"  warning: flown with --force past the pre-flight check, which refuses it: {refused} "
              f"(planquad check shows the margins)")
    print(f"  {result.throughput.line()}")
    if args.video is not None and result.outcome.status in ("diverged", "failed") and result.outcome.steps > 0:
        # The steps it flew are what the video is for here: render them, then report the run's end.
        try:
            _render_video(result.log_path, args.video, args)
        except PlanquadError as error:
            print(f"planquad run: no video of the {result.outcome.steps} steps flown: {printable(str(error), 400)}",
                  file=sys.stderr)
    result.raise_for_outcome()
    if args.video is not None:
        _render_video(result.log_path, args.video, args)
    return 0


def _confined_log(scenario) -> None:
    """A scenario's own `log:` names a .mcap file under the folder you run from (README: "relative
    to the folder you run from"): a scenario from someone else saying `log: /home/you/.bashrc` or
    `../../x` wrote there (over the file with --force). Elsewhere: the user says so with --log."""
    from planquad.errors import OutputError

    log = pathlib.PurePath(str(scenario.log))
    if log.is_absolute() or ".." in log.parts or log.suffix != ".mcap":
        raise OutputError(f"{printable(str(scenario.log), 200)}: the scenario's log is not a .mcap file under the "
                          f"folder you run from; pass --log PATH to write a log there (or elsewhere)")


def _throughput(results) -> str:
    """One line: the simulated steps of the runs and their steps/s."""
    from planquad.experiments.progress import Throughput

    timed = [r.throughput for r in results if r.throughput is not None]
    return "  " + Throughput(sum(t.steps for t in timed), sum(t.seconds for t in timed)).line()


def _interrupt(signum, frame):
    """SIGINT or SIGTERM outside a run's own handling (planquad.experiments.signals): unwinds at
    once like KeyboardInterrupt (outputs cleaned up), the command ends with 128 + signum."""
    raise Interrupted(signum)


def _set_without_value(argv: list[str]) -> str | None:
    """The first `--set PATH` whose PATH has no `=` (its value given as the next word), or None."""
    for word, after in zip(argv, argv[1:]):
        if word == "--":
            return None
        if word == "--set" and "=" not in after:
            return after
    return None


def main(argv: list[str] | None = None) -> int:
    """The command's exit code: 0, 1 or 2 (planquad/errors.py), 128 + signum after a signal.
    Whatever happens, stderr gets one line and no traceback for anything planquad foresees,
    and every text from a file is shown through planquad.printable."""
    loose = _set_without_value(sys.argv[1:] if argv is None else argv)
    if loose is not None:   # `--set plant.mass 1.2`: argparse would only say "unrecognized arguments: 1.2"
        print(f"planquad: error: --set {printable(loose, 120)!r}: expected PATH=VALUE in one word, "
              f"e.g. --set plant.mass=1.2", file=sys.stderr)
        return 2
    words = sys.argv[1:] if argv is None else list(argv)
    parser = _parser(words[0] if words and not words[0].startswith("-") else None)
    args, extra = parser.parse_known_args(argv)
    if extra:       # argparse said 'usage: planquad [-h] COMMAND ...' and nothing of the command's own
        taken = ("one SCENARIO" if args.command in ("run", "check", "compare", "sweep") else
                 "one LOG" if args.command in ("render", "replay") else "LOG...")
        flown = ("; to compare runs already flown, planquad plot or report LOG..." if args.command == "compare"
                 else "")
        given = printable(" ".join(extra), 200)
        parser.exit(2, f"planquad {args.command}: error: unrecognized arguments: {given} (it takes {taken} "
                       f"and its options: planquad {args.command} --help{flown})\n")
    _COMMAND[0] = argv is None          # the process is the command (its arguments from sys.argv)
    _COMMAND[1] = args.command
    if args.command != "run":           # run says when its modules are in
        modules_loaded()
    from planquad.experiments import signals

    signals.forget()
    previous = {s: signal.signal(s, _interrupt) for s in signals.SIGNALS} if _main_thread() else {}
    try:
        code = args.handler(args)
        signum = signals.received()
        if signum is not None and code != 128 + signum:
            # The work had finished when the signal came (a sweep's last block), or went on
            # after it stopped (the logs of a sweep): a signal still ends the command as one.
            print(f"planquad: interrupted by {signal.Signals(signum).name}", file=sys.stderr)
            return 128 + signum
        return code
    except PlanquadError as error:
        print(f"planquad: error: {printable(str(error), ERROR_LIMIT)}", file=sys.stderr)
        return error.exit_code
    except NativeUnavailable as error:
        # The native law or a compiled controller cannot be built here (no C compiler, no
        # numba): what needs it cannot be done on this machine, as a log of another MuJoCo.
        print(f"planquad: error: {printable(str(error), ERROR_LIMIT)}; not possible on this machine",
              file=sys.stderr)
        return 3
    except Interrupted as stop:
        print(f"planquad: interrupted by {stop.name}" + (f" {stop.doing}" if stop.doing else ""),
              file=sys.stderr)
        return stop.exit_code
    except KeyboardInterrupt:       # Ctrl-C where no planquad handler was installed (another thread's)
        print("planquad: interrupted by SIGINT", file=sys.stderr)
        return 130
    except SystemExit as request:
        # A user's code (a factory, a controller, a trajectory) asked the interpreter to exit
        # in the middle of planquad's work: that work failed, whatever the code it gave.
        print(f"planquad: error: user code raised SystemExit({printable(request.code, 60)}) while planquad "
              f"was running it; the command did not finish", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # The reader of stdout went away (`planquad run … | head`): nothing left to tell it.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


# Commands whose process ends without the interpreter's teardown (console()): each writes its
# outputs through files it closes before main() returns.
FAST_EXIT = frozenset({"run"})
_GC_PAUSED = [False]   # console() turned the cyclic collector off for the imports


def modules_loaded() -> None:
    """The command's modules are in (MuJoCo, numpy, planquad's): the cyclic collector that
    console() paused runs again. Importing them allocates ~10^5 objects, hardly any of them
    garbage, and the collector walks the young ones every 700 allocations: ~100 passes, about
    2 % of a `planquad run` at load (a bare `import mujoco` process pays ~80 of them). Frozen
    (gc.freeze), they are not walked again either: only what the command allocates from here is."""
    if _GC_PAUSED[0]:
        import gc

        _GC_PAUSED[0] = False
        gc.freeze()                      # those survivors are never walked again (the run's are)
        gc.enable()


def console() -> None:
    """The process's command (the `planquad` script, `python -m planquad.cli`): main()'s code
    as the exit status. Past main(), the interpreter's own shutdown tears down every module
    (MuJoCo's bindings, numpy: ~0.2 s of a loaded machine, a sixth of a bare `import mujoco`
    process) and writes nothing; so once the command's files are closed (a FAST_EXIT command's
    log is, before main() returns), no other thread runs, the atexit handlers have run and
    stdout and stderr are flushed, the process ends there (os._exit). Under a tracer or a
    profiler (coverage, cProfile: their output comes after), in -X dev mode (its warnings at
    teardown), under -i (its prompt comes after), with another thread alive or a flush failing,
    the interpreter shuts down as usual."""
    import gc

    if gc.isenabled():                   # the cyclic collector, off while the command's modules load
        gc.disable()
        _GC_PAUSED[0] = True
    code = main()
    if _COMMAND[1] in FAST_EXIT:
        _exit_without_teardown(code)
    sys.exit(code)


def _exit_without_teardown(code: int) -> None:
    import atexit
    import os
    import threading

    if (sys.flags.dev_mode or sys.flags.inspect or sys.gettrace() is not None
            or sys.getprofile() is not None or threading.active_count() > 1
            or not isinstance(code, int) or not 0 <= code <= 255):
        return
    atexit._run_exitfuncs()              # as the interpreter would, after its thread joins
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):        # a closed pipe: the interpreter reports it as it would
        return
    if threading.active_count() == 1:    # an atexit handler started none
        os._exit(code)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    console()
