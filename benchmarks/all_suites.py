"""Every suite in turn: localizers, real, planners, speed and thesis, each into
``OUT/<suite>`` with the common options passed on (``--quick``, ``--jobs``, ``--backend``,
``--address``; ``--quick`` runs the localizers in replay only, see `QUICK_EXTRA`). With ``--check DIR`` each suite checks ``DIR/<suite>`` (suites with no
records there are skipped). A suite that fails is reported and the others still run; the
exit status is the worst one.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import traceback

from benchmarks.options import CommonOptions, add_common_arguments, common_options
from benchmarks.report import Column, format_table
from corridor_env.cli import USER_ERRORS, one_line

__all__ = ["NOT_SUITES", "add_arguments", "run", "suite_argv", "suites"]

NOT_SUITES = ("all", "demo")
"""Subcommands that are not suites of their own."""

QUICK_EXTRA = {"localizers": ("--replay",)}
"""What ``all --quick`` adds to a suite's own ``--quick`` to keep the whole under a minute
on 2 cores: the localizers' closed loop is left to the planners suite (and ``demo``)."""


def suites() -> dict[str, str]:
    """Suite name -> module, in the order of the command line's subcommands."""
    from benchmarks.__main__ import SUBCOMMANDS

    return {name: module for name, (module, _) in SUBCOMMANDS.items() if name not in NOT_SUITES}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, "all")


def suite_argv(name: str, opts: CommonOptions) -> list[str] | None:
    """The command line of suite ``name`` under ``opts`` (None: nothing to check there)."""
    argv = ["--out", str(opts.out / name), "--jobs", str(opts.jobs), "--backend", opts.backend]
    if opts.address is not None:
        argv += ["--address", opts.address]
    if opts.quick:
        argv += ["--quick", *QUICK_EXTRA.get(name, ())]
    if opts.check is not None:
        target = opts.check / name
        if not (target / "records").is_dir():
            return None
        argv += ["--check", str(target), "--check-sample", str(opts.check_sample)]
    return argv


def run(args: argparse.Namespace) -> int:
    opts = common_options(args)
    rows = []
    for name, module_name in suites().items():
        argv = suite_argv(name, opts)
        if argv is None:
            rows.append({"suite": name, "status": "skipped (no records)", "seconds": 0.0})
            continue
        print(f"\n=== {name}: python -m benchmarks {name} {' '.join(argv)}\n", flush=True)
        module = importlib.import_module(module_name)
        parser = argparse.ArgumentParser(prog=f"python -m benchmarks {name}")
        module.add_arguments(parser)
        suite_args, ignored = parser.parse_known_args(argv)
        if ignored:
            print(f"({name} takes no {' '.join(a for a in ignored if a.startswith('--'))})")
        start = time.perf_counter()
        try:
            status = int(module.run(suite_args) or 0)
        except USER_ERRORS as err:  # e.g. no data for `real`: one line, the others still run
            print(f"python -m benchmarks {name}: error: {one_line(err)}", file=sys.stderr)
            status = 2
        except Exception:  # one broken suite must not hide the others' results
            traceback.print_exc()
            status = 1
        rows.append({"suite": name, "status": "ok" if status == 0 else f"FAILED ({status})",
                     "seconds": time.perf_counter() - start})
    print()
    print(format_table(rows, [Column("suite", "suite"), Column("status", "status"),
                              Column("time [s]", "seconds", "{:.1f}".format)], title="all suites"))
    return 0 if all(r["status"] == "ok" or r["status"].startswith("skipped") for r in rows) else 1
