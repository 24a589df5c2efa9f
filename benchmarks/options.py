"""The options every ``python -m benchmarks`` subcommand shares.

``add_common_arguments(parser, name)`` adds ``--quick``, ``--out DIR``, ``--jobs N``,
``--backend {local,ray}``, ``--address``, ``--check DIR`` and ``--check-sample N``;
``common_options(args)`` validates them into a `CommonOptions`. A subcommand's ``run``
starts with ``if opts.check: return run_check(opts)`` (see `benchmarks.sweep`).
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from pathlib import Path

from benchmarks.parallel import BACKENDS
from corridor_env.cli import non_negative_int, positive_int

__all__ = ["CommonOptions", "add_common_arguments", "common_options", "default_jobs"]


def default_jobs() -> int:
    """The CPUs this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@dataclass(frozen=True)
class CommonOptions:
    """Validated common options.

    ``quick``: the short run (a minute or less on 2 cores). ``out``: results folder
    (records under ``out/records``, summary JSON, PNG plots). ``jobs``: parallel workers.
    ``backend``: ``local`` processes or ``ray``. ``address``: an existing Ray cluster.
    ``check``: a results folder whose records are re-run and compared instead of running
    the suite; ``check_sample``: how many of its records to re-run (0: all).
    """

    quick: bool = False
    out: Path = Path("results")
    jobs: int = 1
    backend: str = "local"
    address: str | None = None
    check: Path | None = None
    check_sample: int = 5

    def __post_init__(self) -> None:
        if self.jobs < 1:
            raise ValueError(f"--jobs must be >= 1, got {self.jobs}")
        if self.backend not in BACKENDS:
            raise ValueError(f"--backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.address is not None and self.backend != "ray":
            raise ValueError("--address needs --backend ray")
        if self.check_sample < 0:
            raise ValueError(f"--check-sample must be >= 0, got {self.check_sample}")
        if self.check is not None and not self.check.is_dir():
            raise ValueError(f"--check {self.check}: no such folder")


def add_common_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Add the shared options; ``name`` picks the default results folder ``results/<name>``."""
    group = parser.add_argument_group("common options")
    group.add_argument("--quick", action="store_true",
                       help="short run: a minute or less on 2 cores")
    group.add_argument("--out", type=Path, default=Path("results") / name, metavar="DIR",
                       help="results folder: records/, summary JSON, PNG plots "
                            "(default: %(default)s); a rerun resumes what is missing (records "
                            "are reused by configuration and package version: after changing "
                            "code, use a fresh DIR)")
    group.add_argument("--jobs", type=positive_int, default=default_jobs(), metavar="N",
                       help="parallel workers (default: the CPUs available, %(default)s)")
    group.add_argument("--backend", choices=BACKENDS, default="local",
                       help="local processes (default) or a Ray cluster")
    group.add_argument("--address", default=None, metavar="ADDR",
                       help="join an existing Ray cluster (with --backend ray); "
                            "otherwise a local Ray instance is started")
    group.add_argument("--check", type=Path, default=None, metavar="DIR",
                       help="re-run a sample of the records in DIR and confirm identical "
                            "results, instead of running the suite")
    group.add_argument("--check-sample", type=non_negative_int, default=5, metavar="N",
                       help="records to re-run with --check (0: all; default: %(default)s)")


def common_options(args: argparse.Namespace) -> CommonOptions:
    """The validated common options of parsed ``args``."""
    return CommonOptions(
        quick=bool(args.quick),
        out=Path(args.out),
        jobs=int(args.jobs),
        backend=str(args.backend),
        address=args.address,
        check=None if args.check is None else Path(args.check),
        check_sample=int(args.check_sample),
    )
