"""Every README code block runs as written.

Each ```python block runs in a fresh interpreter in an empty folder (the one that talks
to ``/dev/ttyUSB0`` gets an emulated LMS 200's pseudo-terminal in its place). Each
``python -m ...`` command line in the text is checked against its command line's parser:
the module and subcommand exist and take every option the README gives them
(``[--opt]`` optional parts included). ``make`` targets exist in the Makefile.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
DEVICE = "/dev/ttyUSB0"


def fenced_blocks(text: str) -> list[tuple[str, str, int]]:
    """(language, code, first line number) of every fenced block."""
    blocks, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = re.match(r"^```(\S*)", lines[i])
        if m:
            start = i + 1
            j = start
            while not lines[j].startswith("```"):
                j += 1
            blocks.append((m.group(1), "\n".join(lines[start:j]) + "\n", start + 1))
            i = j
        i += 1
    return blocks


def command_lines(text: str) -> list[str]:
    """Every ``python -m`` command of an indented (4-space) shell block."""
    return [line.strip() for line in text.splitlines()
            if line.startswith("    python -m ")]


PYTHON = [(code, n) for lang, code, n in fenced_blocks(README) if lang == "python"]
COMMANDS = command_lines(README)


def test_the_readme_has_blocks_to_check():
    assert len(PYTHON) >= 4 and len(COMMANDS) >= 10


@pytest.mark.parametrize("code,line", PYTHON, ids=[f"line{n}" for _, n in PYTHON])
def test_python_block_runs(code, line, tmp_path):
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "MPLBACKEND": "Agg"}
    if DEVICE in code:
        from corridor_env import scenarios
        from hardware.lms200.emulator import Emulator, EmulatorConfig, world_source

        source = world_source("straight", scenarios.load("straight").start)
        with Emulator(source, config=EmulatorConfig(time_scale=20.0)) as emu:
            done = _run(code.replace(DEVICE, emu.serve_pty()), tmp_path, env)
    else:
        done = _run(code, tmp_path, env)
    assert done.returncode == 0, f"README line {line}:\n{done.stderr[-3000:]}"


def _run(code: str, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


def _parser(module: str) -> argparse.ArgumentParser:
    """``build_parser()`` of the module ``python -m module`` runs."""
    package = importlib.util.find_spec(module).submodule_search_locations is not None
    mod = importlib.import_module(f"{module}.__main__" if package else module)
    return mod.build_parser()


def _subparser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser | None:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices.get(name)
    return None


def _options_from_help(module: str, sub: str | None) -> set[str]:
    """The options ``python -m module [sub] --help`` lists (a command line without
    ``build_parser``)."""
    argv = [sys.executable, "-m", module, *([sub] if sub else []), "--help"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, f"{' '.join(argv[1:])}: {done.stderr[-500:]}"
    return set(re.findall(r"(--[\w-]+)", done.stdout))


@pytest.mark.parametrize("line", COMMANDS)
def test_command_line_takes_its_options(line):
    tokens = shlex.split(line.split(" #")[0].replace("[", " ").replace("]", " "))
    assert tokens[:2] == ["python", "-m"], line
    module, rest = tokens[2], tokens[3:]
    sub = rest[0] if rest and not rest[0].startswith("-") else None
    try:
        parser = _parser(module)
    except AttributeError:  # no build_parser(): ask the command itself
        known = _options_from_help(module, sub)
    else:
        if sub is not None:
            parser = _subparser(parser, sub)
            assert parser is not None, f"{line}: no subcommand {sub!r} in python -m {module}"
        known = {opt for action in parser._actions for opt in action.option_strings}
    used = {t.split("=")[0] for t in rest if t.startswith("--")}
    assert used <= known, f"{line}: python -m {module} does not take {sorted(used - known)}"


def test_make_targets_exist():
    makefile = (ROOT / "Makefile").read_text()
    for lang, code, _ in fenced_blocks(README):
        if lang == "sh":
            for target in re.findall(r"^make (\w+)", code, flags=re.M):
                assert re.search(rf"^{target}:", makefile, flags=re.M), target


def test_scenarios_are_reachable_after_a_bare_import():
    code = ("import corridor_env, sys; names = corridor_env.scenarios.available(); "
            "assert 'straight' in names and 'u_trap' in names, names")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
