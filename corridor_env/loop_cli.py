"""The ``python -m corridor_env.loop`` command line: run one episode, report and save it."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from corridor_env.episode_plots import animate_episode, plot_episode
from corridor_env.platform import PlatformFault

__all__ = ["build_parser", "main"]


def _parse_params(values: list[str], what: str) -> dict[str, Any]:
    """``name=value`` pairs; values parsed as JSON where possible (numbers, lists), else text."""
    out: dict[str, Any] = {}
    for item in values:
        name, sep, raw = item.partition("=")
        if not sep or not name:
            raise ValueError(f"{what} entries must be name=value, got {item!r}")
        try:
            out[name] = json.loads(raw)
        except json.JSONDecodeError:
            out[name] = raw
    return out


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m corridor_env.loop`` command line."""
    p = argparse.ArgumentParser(prog="python -m corridor_env.loop",
                                description="Run one closed-loop episode (localize, plan, "
                                            "control, step) and report it.")
    p.add_argument("--scenario", default="straight", help="built-in scenario name or TOML path")
    p.add_argument("--localizer", default="split_merge")
    p.add_argument("--planner", default="potential_field",
                   help="planner name, or 'none' to run open loop (a log)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="world goal [m]")
    p.add_argument("--use-map", action="store_true", help="give the scenario walls to the planner")
    p.add_argument("--max-steps", type=int)
    p.add_argument("--planner-param", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--localizer-param", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--platform", default="sim",
                   help="what the loop drives: sim (default), twin, log or robot "
                        "(see corridor_env.platform.PLATFORMS)")
    p.add_argument("--platform-param", action="append", default=[], metavar="NAME=VALUE",
                   help="a platform setting, e.g. log=run.clf, can=socketcan:can0")
    p.add_argument("--record", metavar="CLF", help="record the run to this CARMEN log as it runs")
    p.add_argument("--render", action="store_true", help="show the episode live (pygame window)")
    p.add_argument("--plot", metavar="PNG", help="save a plot of the paths")
    p.add_argument("--animate", metavar="GIF", help="save an animation of the episode")
    p.add_argument("--out", metavar="DIR",
                   help="save episode.json, episode.clf (CARMEN) and TUM files here")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one episode from the command line; exit status 0 on success, 1 on failure,
    2 on bad input."""
    # lazy: corridor_env.loop re-exports this main, so it cannot be imported at the top
    from corridor_env.loop import run_episode

    args = build_parser().parse_args(argv)
    try:
        result = run_episode(
            scenario=args.scenario, localizer=args.localizer,
            planner=None if args.planner == "none" else args.planner,
            seed=args.seed, goal=args.goal, use_map=args.use_map, max_steps=args.max_steps,
            planner_params=_parse_params(args.planner_param, "--planner-param"),
            localizer_params=_parse_params(args.localizer_param, "--localizer-param"),
            render_mode="human" if args.render else None, platform=args.platform,
            platform_params=_parse_params(args.platform_param, "--platform-param"),
            record=args.record,
        )
        saved = result.save_all(args.out) if args.out else []
        if args.plot:
            saved.append(plot_episode(result, args.plot))
        if args.animate:
            saved.append(animate_episode(result, args.animate))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except PlatformFault as err:  # the platform could not start (no bus, no laser)
        print(f"error: {err}", file=sys.stderr)
        return 1
    summary = result.summary()
    summary.pop("config")
    for key, value in summary.items():
        print(f"{key:>24}: {value}")
    latency = ", ".join(f"{stage} {1e3 * s:.2f}" for stage, s in result.stage_time_s.items())
    print(f"{'median latency [ms]':>24}: {latency}")
    for path in saved:
        print(f"{'saved':>24}: {path}")
    return 0 if result.success else 1
