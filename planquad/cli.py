"""The `planquad` command: wiring only, no maths.

Heavy modules (mujoco, numpy, the simulation) are imported inside the commands,
so `planquad --help` stays fast.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from planquad.errors import PlanquadError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="planquad",
        description="Inversion-based feedforward + time-varying LQR for a planar quadrotor, in MuJoCo.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    run = commands.add_parser("run", help="simulate a scenario, write its MCAP log, print a summary",
                              description="Simulate SCENARIO (YAML) closed-loop in MuJoCo; log every "
                                          "step to MCAP and print the tracking errors.")
    run.add_argument("scenario", type=pathlib.Path, metavar="SCENARIO")
    run.add_argument("--log", type=pathlib.Path, metavar="PATH",
                     help="MCAP log to write (default: the scenario's `log`, else logs/<name>.mcap)")
    run.add_argument("--force", action="store_true", help="overwrite an existing log")
    run.set_defaults(handler=_run)
    return parser


def _run(args: argparse.Namespace) -> int:
    from planquad.run import run_scenario, format_summary

    result = run_scenario(args.scenario, log_path=args.log, overwrite=args.force)
    print(format_summary(result))
    if result.outcome.status != "completed":
        print(f"planquad: run {result.outcome.status}: {result.outcome.reason}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.handler(args)
    except PlanquadError as error:
        print(f"planquad: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print("planquad: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
