"""`python -m benchmarks SUBCOMMAND --help` works for every subcommand, with the common options."""

import subprocess
import sys

import pytest

from benchmarks.__main__ import SUBCOMMANDS, build_parser

EVERY = ("--quick", "--out")
SWEEP = ("--jobs", "--backend", "--address", "--check")
FIGURES_ONLY = ("thesis",)
"""Subcommands that draw figures in one process and keep no records: no --jobs/--backend."""


@pytest.mark.parametrize("name", list(SUBCOMMANDS))
def test_every_subcommand_has_help_with_the_common_options(name, capsys):
    parser = build_parser()
    with pytest.raises(SystemExit) as exit_info:
        parser.parse_args([name, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert f"benchmarks {name}" in text
    wanted = EVERY + ("--check",) if name in FIGURES_ONLY else EVERY + SWEEP
    missing = [option for option in wanted if option not in text]
    assert not missing, f"{name} lacks {missing}"


def test_entry_point_lists_the_subcommands():
    done = subprocess.run([sys.executable, "-m", "benchmarks", "--help"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    for name in SUBCOMMANDS:
        assert name in done.stdout
