"""The common options and the `all` subcommand's command lines."""

import argparse
from pathlib import Path

import pytest

from benchmarks.all_suites import suite_argv, suites
from benchmarks.options import CommonOptions, add_common_arguments, common_options
from benchmarks.parallel import run_tasks
from benchmarks.synthetic import dead_reckoning_task


def parse(argv):
    parser = argparse.ArgumentParser()
    add_common_arguments(parser, "thing")
    return common_options(parser.parse_args(argv))


def test_defaults_and_values():
    opts = parse([])
    assert opts.out == Path("results/thing") and opts.backend == "local" and opts.jobs >= 1
    assert not opts.quick and opts.check is None
    opts = parse(["--quick", "--out", "x", "--jobs", "3", "--backend", "ray", "--address", "auto"])
    assert (opts.quick, opts.out, opts.jobs, opts.backend, opts.address) == (
        True, Path("x"), 3, "ray", "auto")


@pytest.mark.parametrize("argv,match", [
    (["--jobs", "0"], "--jobs"),
    (["--address", "auto"], "--backend ray"),
    (["--check-sample", "-1"], "--check-sample"),
    (["--check", "/nonexistent/dir"], "no such folder"),
])
def test_bad_options_name_the_option(argv, match, capsys):
    """Rejected when parsed (argparse's exit 2) or when validated (ValueError), named."""
    with pytest.raises((ValueError, SystemExit)) as info:
        parse(argv)
    text = str(info.value) if isinstance(info.value, ValueError) else capsys.readouterr().err
    assert match in text


def test_run_tasks_rejects_bad_backend(tmp_path):
    with pytest.raises(ValueError, match="backend"):
        list(run_tasks(dead_reckoning_task, [{}], tmp_path, backend="slurm"))
    with pytest.raises(ValueError, match="address"):
        list(run_tasks(dead_reckoning_task, [{}], tmp_path, address="auto"))


def test_all_passes_the_common_options_on(tmp_path):
    names = list(suites())
    assert names == ["localizers", "real", "planners", "speed", "thesis"]
    opts = CommonOptions(quick=True, out=tmp_path, jobs=2, backend="ray", address="auto")
    assert suite_argv("real", opts) == ["--out", str(tmp_path / "real"), "--jobs", "2",
                                        "--backend", "ray", "--address", "auto", "--quick"]
    (tmp_path / "localizers" / "records").mkdir(parents=True)
    check_all = CommonOptions(out=tmp_path / "o", jobs=1, check=tmp_path)
    assert suite_argv("localizers", check_all)[-4:] == [
        "--check", str(tmp_path / "localizers"), "--check-sample", "5"]
    assert suite_argv("speed", check_all) is None  # nothing recorded there: skipped
