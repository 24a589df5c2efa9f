"""Every command line answers a user's mistake with one line on stderr and exit status 2,
before any work starts, and has ``--version``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.__main__ import SUBCOMMANDS
from benchmarks.__main__ import main as benchmarks_main
from corridor_env.cli import version_text
from corridor_env.loop_cli import main as loop_main
from corridor_env.scenarios import main as scenarios_main
from hardware.drives.__main__ import main as drives_main
from hardware.lms200.__main__ import main as lms200_main
from hardware.logs import main as logs_main

DATA = Path(__file__).parent / "data"
RELATIONS = DATA / "intel_excerpt.relations"

CLIS = {
    "benchmarks": benchmarks_main,
    "corridor_env.loop": loop_main,
    "hardware.lms200": lms200_main,
    "hardware.logs": logs_main,
    "corridor_env.scenarios": scenarios_main,
    "hardware.drives": drives_main,
}


def exit_status(main, argv) -> int:
    """``main(argv)``'s exit status, whether it returns it or argparse exits."""
    try:
        return main(argv)
    except SystemExit as stop:
        return stop.code


def assert_one_line_error(capsys, status: int, *words: str) -> str:
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    assert "error:" in err and "Traceback" not in err
    for word in words:
        assert word in err, err
    return err


@pytest.mark.parametrize("name", list(CLIS))
def test_every_cli_has_version(name, capsys):
    assert exit_status(CLIS[name], ["--version"]) == 0
    assert version_text() in capsys.readouterr().out


def test_version_comes_from_the_installed_distribution():
    from importlib.metadata import version

    assert version_text() == f"corridor-env {version('corridor-env')}"


@pytest.fixture
def empty_log(tmp_path):
    path = tmp_path / "empty.clf"
    path.write_text("")
    return path


@pytest.fixture
def corrupt_log(tmp_path):
    path = tmp_path / "corrupt.clf"
    path.write_text("# a comment\nFLASER 3 1.0 2.0\n")
    return path


def test_benchmarks_user_errors(tmp_path, capsys, empty_log, corrupt_log):
    out = ["--out", str(tmp_path / "out")]
    cases = [
        (["localizers", "--scenarios", "nope", *out], ("unknown scenario 'nope'",)),
        (["localizers", "--seeds", "0", *out], ("seeds", "0")),
        (["localizers", "--localizers", "nope", *out], ("nope",)),
        (["planners", "--seeds", "0", *out], ("seeds",)),
        (["demo", "--scenario", "stright", *out], ("stright",)),
        (["demo", "--planner", "nope", *out], ("unknown planner 'nope'",)),
        (["speed", "--jobs", "0", *out], ("--jobs",)),
        (["real", "--log", str(tmp_path / "missing.clf"), "--relations", str(RELATIONS), *out],
         ("missing.clf",)),
        (["real", "--log", str(empty_log), "--relations", str(RELATIONS), *out],
         (str(empty_log), "no ODOM or laser line")),
        (["real", "--log", str(corrupt_log), "--relations", str(RELATIONS), *out],
         (f"{corrupt_log} line 2", "FLASER")),
        (["nope"], ("nope",)),
    ]
    for argv, words in cases:
        assert_one_line_error(capsys, exit_status(benchmarks_main, argv), *words)
    assert not (tmp_path / "out").exists()  # nothing ran


def test_every_benchmark_subcommand_rejects_a_bad_option_in_one_line(capsys):
    for name in SUBCOMMANDS:
        assert_one_line_error(capsys, exit_status(benchmarks_main, [name, "--no-such-option"]),
                              "--no-such-option")


def test_loop_user_errors_come_before_the_episode(tmp_path, capsys):
    taken = tmp_path / "taken.png"
    taken.write_bytes(b"not a plot")
    folder = tmp_path / "episode"
    folder.mkdir()
    (folder / "episode.json").write_text("{}")
    cases = [
        (["--scenario", "stright"], ("stright",)),
        (["--max-steps", "0"], ("--max-steps",)),
        (["--planner", "nope"], ("unknown planner",)),
        (["--localizer", "nope", "--max-steps", "2"], ("unknown localizer 'nope'",)),
        (["--plot", str(taken), "--max-steps", "2"], (str(taken), "--overwrite")),
        (["--out", str(folder), "--max-steps", "2"], ("episode.json", "--overwrite")),
        (["--planner-param", "oops", "--max-steps", "2"], ("name=value",)),
        (["--record", str(taken), "--max-steps", "2"], (str(taken), "--overwrite")),
    ]
    for argv, words in cases:
        assert_one_line_error(capsys, exit_status(loop_main, argv), *words)
    assert taken.read_bytes() == b"not a plot"
    assert sorted(p.name for p in folder.iterdir()) == ["episode.json"]


def test_loop_overwrite_replaces_the_outputs(tmp_path, capsys):
    plot = tmp_path / "run.png"
    plot.write_bytes(b"old")
    folder = tmp_path / "episode"
    log = tmp_path / "run.clf"
    log.write_text("old")
    argv = ["--max-steps", "3", "--plot", str(plot), "--out", str(folder), "--record", str(log),
            "--overwrite"]
    assert exit_status(loop_main, argv) in (0, 1)  # 3 steps: the goal is not reached
    assert exit_status(loop_main, argv) in (0, 1)  # and again, over its own files
    assert plot.read_bytes()[:4] == b"\x89PNG"
    assert (folder / "episode.json").stat().st_size > 0
    assert log.read_text().count("\nFLASER ") == 4  # replaced: the reset and three steps
    assert "error" not in capsys.readouterr().err


def test_lms200_user_errors(tmp_path, capsys):
    cases = [
        (["emulate", "--scenario", "nope"], ("unknown scenario 'nope'",)),
        (["emulate", "--log", str(tmp_path / "missing.clf")], ("missing.clf",)),
        (["record", "--port", "/dev/null", "--out", str(tmp_path / "x.clf"), "--count", "-1"],
         ("--count",)),
        (["info", "--port", "/dev/null", "--baud", "1234"], ("--baud",)),
        (["emulate", "--duration", "-1"], ("--duration",)),
    ]
    for argv, words in cases:
        assert_one_line_error(capsys, exit_status(lms200_main, argv), *words)


def test_logs_user_errors(tmp_path, capsys, empty_log, corrupt_log):
    out = str(tmp_path / "out.bag")
    for argv, words in ((["convert", str(tmp_path / "missing.clf"), out], ("missing.clf",)),
                        (["convert", str(empty_log), out], (str(empty_log),)),
                        (["convert", str(corrupt_log), out], ("line 2",))):
        assert_one_line_error(capsys, exit_status(logs_main, argv), *words)
    assert not (tmp_path / "out.bag").exists()


@pytest.mark.parametrize("name", list(CLIS))
def test_every_cli_rejects_a_bad_command_line_in_one_line(name, capsys):
    assert_one_line_error(capsys, exit_status(CLIS[name], ["--no-such-option"]))


def test_entry_points_print_one_line_and_no_traceback(tmp_path):
    """The same through ``python -m``, as a user runs it."""
    for argv in (["benchmarks", "demo", "--scenario", "stright"],
                 ["corridor_env.loop", "--scenario", "stright"],
                 ["benchmarks", "localizers", "--seeds", "0", "--out", str(tmp_path)]):
        done = subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 2, done.stderr
        assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr, done.stderr
