"""Command line: ``python -m benchmarks SUBCOMMAND [options]``.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int`` (the exit status).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from corridor_env.cli import ArgumentParser, add_version, run_cli

PROG = "python -m benchmarks"

SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "localizers": ("benchmarks.localizer_suite", "compare the localizers on simulated suites"),
    "real": ("benchmarks.real_data", "replay a recorded CARMEN log and score it on relations"),
    "planners": ("benchmarks.planner_suite", "compare the planners on scenarios x seeds"),
    "speed": ("benchmarks.speed", "ray cast, env.step, vector env and per-method timings"),
    "thesis": ("benchmarks.thesis", "regenerate the thesis's experiments as figures"),
    "all": ("benchmarks.all_suites", "every suite above"),
    "demo": ("benchmarks.demo", "the main job: one closed-loop episode + quick localizer comparison"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(prog=PROG, description=__doc__)
    add_version(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="SUBCOMMAND")
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=module.__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run a subcommand; a user's mistake is one line on stderr and exit status 2."""
    args = build_parser().parse_args(argv)
    return run_cli(f"{PROG} {args.command}", lambda: args._module.run(args))


if __name__ == "__main__":
    sys.exit(main())
