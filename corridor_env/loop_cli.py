"""The ``python -m corridor_env.loop`` command line: run one episode, report and save it."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from corridor_env.cli import (
    ArgumentParser,
    add_version,
    non_negative_float,
    non_negative_int,
    planner_name,
    positive_int,
    run_cli,
    scenario_spec,
)
from corridor_env.episode import new_path, saved_paths
from corridor_env.episode_plots import animate_episode, plot_episode
from corridor_env.platform import PlatformFault

PROG = "python -m corridor_env.loop"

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


def _planner(text: str) -> str:
    """A planner name, or ``none`` (open loop)."""
    return text if text == "none" else planner_name(text)


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m corridor_env.loop`` command line."""
    p = ArgumentParser(prog=PROG, description="Run one closed-loop episode (localize, plan, "
                                              "control, step) and report it.")
    add_version(p)
    p.add_argument("--scenario", default="straight", type=scenario_spec,
                   help="built-in scenario name or TOML path")
    p.add_argument("--localizer", default="split_merge",
                   help="localizer name, or ground_truth (the planner gets the true pose)")
    p.add_argument("--planner", default="potential_field", type=_planner,
                   help="planner name, or 'none' to run open loop (a log)")
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="world goal [m]")
    p.add_argument("--use-map", action="store_true", help="give the scenario walls to the planner")
    p.add_argument("--max-steps", type=positive_int)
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
    p.add_argument("--bag", choices=("mcap", "sqlite3", "ros1"), default=None,
                   help="with --out, also save the episode as a ROS bag there: a ROS 2 bag "
                        "folder episode_bag (mcap or sqlite3) or a ROS 1 episode.bag")
    p.add_argument("--overwrite", action="store_true",
                   help="replace existing --plot, --animate, --out and --mcap files "
                        "(default: refuse)")
    live = p.add_argument_group("live view in Foxglove (corridor_env.live)")
    live.add_argument("--foxglove", action="store_true",
                      help="serve a Foxglove WebSocket while the episode runs (open it in "
                           "Foxglove: Open connection, ws://HOST:PORT)")
    live.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                      help="address to bind (default: %(default)s, this machine only; "
                           "0.0.0.0 for every interface)")
    live.add_argument("--foxglove-port", type=non_negative_int, default=8765, metavar="PORT",
                      help="port to serve (0: any free one; default: %(default)s)")
    live.add_argument("--foxglove-speed", type=non_negative_float, default=1.0, metavar="X",
                      help="pace the episode at X times real time (0: as fast as it runs; "
                           "default: %(default)s)")
    live.add_argument("--foxglove-wait", type=non_negative_float, default=0.0, metavar="S",
                      help="wait up to S seconds for Foxglove to subscribe before starting")
    live.add_argument("--mcap", metavar="FILE",
                      help="write the live view's messages to this MCAP file (with or without "
                           "--foxglove)")
    return p


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse existing outputs (without --overwrite) before the episode runs."""
    files = [Path(f) for f in (args.plot, args.animate) if f]
    if args.bag and not args.out:
        raise ValueError("--bag needs --out (the folder to save the bag in)")
    if args.out:
        files += saved_paths(args.out)
        bag = Path(args.out) / ("episode.bag" if args.bag == "ros1" else "episode_bag")
        if args.bag and bag.exists() and not args.overwrite:
            raise ValueError(f"{bag} exists; refusing to overwrite it (allow it with --overwrite)")
    for f in files:
        new_path(f, args.overwrite)
    if args.mcap:
        new_path(args.mcap, args.overwrite)
    if args.record:
        new_path(args.record, args.overwrite)


def _live_view(args: argparse.Namespace) -> Any:
    """The `corridor_env.live.LiveView` that ``--foxglove`` / ``--mcap`` ask for, or None."""
    if not (args.foxglove or args.mcap):
        return None
    from corridor_env.live import LiveView

    live = LiveView(port=args.foxglove_port if args.foxglove else None, host=args.foxglove_host,
                    mcap=args.mcap, overwrite=args.overwrite,
                    speed=args.foxglove_speed if args.foxglove else 0.0,
                    wait_s=args.foxglove_wait)
    if live.url:
        print(f"foxglove: serving {live.url} (Foxglove: Open connection, Foxglove WebSocket)",
              file=sys.stderr, flush=True)
    return live


def main(argv: list[str] | None = None) -> int:
    """Run one episode from the command line; exit status 0 on success, 1 on failure,
    2 on bad input (one line on stderr, checked before the episode runs)."""
    args = build_parser().parse_args(argv)
    return run_cli(PROG, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    # lazy: corridor_env.loop re-exports this main, so it cannot be imported at the top
    from corridor_env.loop import run_episode

    planner_params = _parse_params(args.planner_param, "--planner-param")
    localizer_params = _parse_params(args.localizer_param, "--localizer-param")
    platform_params = _parse_params(args.platform_param, "--platform-param")
    _check_outputs(args)
    live = _live_view(args)
    try:
        result = run_episode(
            scenario=args.scenario, localizer=args.localizer,
            planner=None if args.planner == "none" else args.planner,
            seed=args.seed, goal=args.goal, use_map=args.use_map, max_steps=args.max_steps,
            planner_params=planner_params, localizer_params=localizer_params,
            render_mode="human" if args.render else None, platform=args.platform,
            platform_params=platform_params, record=args.record,
            record_overwrite=args.overwrite, observer=live,
        )
    except PlatformFault as err:  # the platform could not start (no bus, no laser)
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 1
    finally:
        if live is not None:
            live.close()
    saved = result.save_all(args.out, overwrite=args.overwrite, bag=args.bag) if args.out else []
    if args.plot:
        saved.append(plot_episode(result, args.plot, overwrite=args.overwrite))
    if args.animate:
        saved.append(animate_episode(result, args.animate, overwrite=args.overwrite))
    summary = result.summary()
    summary.pop("config")
    for key, value in summary.items():
        print(f"{key:>24}: {value}")
    latency = ", ".join(f"{stage} {1e3 * s:.2f}" for stage, s in result.stage_time_s.items())
    print(f"{'median latency [ms]':>24}: {latency}")
    for path in saved:
        print(f"{'saved':>24}: {path}")
    return 0 if result.success else 1
