"""Speed: ray cast, env.step, vector env and per-method timings, beside a numpy ray cast.

Every figure is a median of wall-clock timings taken in this run, next to a plain numpy
all-pairs ray cast of the same 181-beam scan timed in the same run, and the targets of
design section 8 are ratios to it, so that they hold on a quiet and on a busy machine
alike: env.step on straight <= 0.35x the numpy scan; on university, people included,
<= 2x straight; the vector env >= 20 robot-steps in the time of one numpy scan at 64
robots, and no lower rate at 256 and 1024 (within 10 %, the noise of a shared machine);
one scan <= 20 us and at most 2x slower at 500 segments than at 20; split & merge, wall
distance <= 0.5 ms, RANSAC + GA <= 2 ms, ICP <= 0.3 ms per update, potential field step
<= 20 us. The "meets" column says yes or no for each target; the load average is printed.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.options import add_common_arguments
from benchmarks.records import write_json_atomic
from benchmarks.report import Column, format_table
from corridor_env import scenarios
from corridor_env.env import CorridorEnv
from corridor_env.geometry import Pose2D, Scan
from corridor_env.lms200_model import LMS200Config, SimulatedLMS200
from corridor_env.vector_env import CorridorVectorEnv
from corridor_env.world import World

__all__ = ["add_arguments", "run", "numpy_all_pairs", "box_corridor", "median_us"]

VECTOR_SIZES = (64, 256, 1024)
ENV_STEP_GOAL = 0.35  # env.step on straight / the numpy scan
UNIVERSITY_GOAL = 2.0  # env.step on university / on straight
VECTOR_GOAL = 20.0  # robot-steps per numpy scan time, 64 robots
RATE_TOLERANCE = 0.9  # 256 and 1024 robots: at least this share of the 64-robot rate


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The common options; only ``--quick`` and ``--out`` apply (timings run in one process)."""
    add_common_arguments(parser, "speed")


def numpy_all_pairs(segments: np.ndarray, x: float, y: float, angles: np.ndarray,
                    max_range: float) -> np.ndarray:
    """The reference: nearest hit of every ray against every segment, in plain numpy."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    a = segments[:, :2]
    e = segments[:, 2:] - a
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    w = a - np.array([x, y])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / den
    t = np.where((t >= 0) & (u >= 0) & (u <= 1), t, np.inf)
    best = t.min(axis=1)
    best[best > max_range] = np.inf
    return best


def box_corridor(n_segments: int) -> scenarios.Scenario:
    """A 30 x 3 m corridor (4 walls) with (n_segments - 4) / 4 small boxes along its sides."""
    if n_segments < 4 or n_segments % 4:
        raise ValueError(f"n_segments must be a multiple of 4 and >= 4, got {n_segments}")
    n_boxes = (n_segments - 4) // 4
    xs = np.linspace(1.5, 28.5, max((n_boxes + 1) // 2, 1))
    boxes = [{"shape": "box", "center": [float(xs[k // 2]), 1.1 if k % 2 else -1.1],
              "size": [0.2, 0.2]} for k in range(n_boxes)]
    return scenarios.from_mapping({
        "name": f"box_corridor_{n_segments}",
        "corridor": [{"path": [[0, 0], [30, 0]], "width": 3.0}], "obstacle": boxes,
        "start": {"pose": [10, 0, 0.3]}, "goal": {"position": [28, 0]}}, "speed")


def median_us(fn: Callable[[], Any], repeats: int, inner: int = 1) -> tuple[float, float]:
    """Median and 99th percentile [us] of ``repeats`` timings of ``inner`` calls each."""
    fn()
    times = np.empty(repeats)
    for k in range(repeats):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        times[k] = (time.perf_counter() - t0) / inner
    return float(np.median(times) * 1e6), float(np.percentile(times, 99) * 1e6)


def _row(name: str, median: float, p99: float, numpy_us: float, target: str,
         unit: str = "us", meets: bool | None = None) -> dict[str, Any]:
    return {"what": name, "median": median, "p99": p99, "unit": unit,
            "vs_numpy": (f"{median / numpy_us:.2f}x" if unit == "us"
                         else f"{median * numpy_us * 1e-6:.1f} per scan"),
            "target": target, "meets": None if meets is None else ("yes" if meets else "no"),
            "numpy_us": numpy_us}


def _pymunk_scan_us(world: World, sensor: Pose2D, angles: np.ndarray,
                    reps: int) -> tuple[float, float]:
    """The same scan through pymunk's public ``segment_query_first``, once per beam."""
    import pymunk

    everything = pymunk.ShapeFilter()
    start = (sensor.x, sensor.y)
    ends = [(sensor.x + 82.0 * math.cos(a + sensor.theta),
             sensor.y + 82.0 * math.sin(a + sensor.theta)) for a in angles]

    def scan() -> None:
        for end in ends:
            world.space.segment_query_first(start, end, 0.0, everything)

    return median_us(scan, reps)


def _scan_rows(reps: int) -> tuple[list[dict[str, Any]], float]:
    rows = []
    laser = SimulatedLMS200(LMS200Config())
    angles = laser.geometry.angles
    pose = Pose2D(10.0, 0.0, 0.3)
    generator = np.random.default_rng(0)
    numpy20 = math.nan
    scan_us = {}
    for m in (20, 500):
        world = World(box_corridor(m))
        sensor = laser.sensor_pose(pose)
        ref = numpy_all_pairs(world.segments, sensor.x, sensor.y, angles + sensor.theta, 82.82)
        ours, _ = laser.true_ranges(world, pose)
        if not np.allclose(np.nan_to_num(ours, posinf=-1), np.nan_to_num(ref, posinf=-1), atol=1e-9):
            raise RuntimeError("fast ray cast disagrees with the numpy all-pairs reference")
        np_med, _ = median_us(lambda w=world, s=sensor: numpy_all_pairs(
            w.segments, s.x, s.y, angles + s.theta, 82.82), max(reps // 10, 20))
        if m == 20:
            numpy20 = np_med
        med, p99 = median_us(lambda w=world: laser.true_ranges(w, pose), reps, 10)
        scan_us[m] = med
        if m == 20:
            rows.append(_row(f"ray cast 181 beams, {m} segments", med, p99, numpy20, "<= 20 us",
                             meets=med <= 20.0))
            full, full99 = median_us(lambda w=world: laser.measure(w, pose, 0.0, generator),
                                     reps, 10)
            rows.append(_row("LMS 200 scan incl. sensor model, 20 segments", full, full99,
                             numpy20, "-"))
            pm, pm99 = _pymunk_scan_us(world, sensor, angles, max(reps // 20, 10))
            rows.append(_row("pymunk segment_query_first x 181 (reference)", pm, pm99, numpy20,
                             "-"))
        else:
            ratio = scan_us[500] / scan_us[20]
            rows.append({**_row(f"ray cast 181 beams, {m} segments", med, p99, numpy20,
                                "<= 2x the 20-segment scan", meets=ratio <= 2.0),
                         "note": f"scan at 500 / at 20 segments: {ratio:.2f}x (target <= 2x)"})
    return rows, numpy20


def _env_step_us(scenario: str, reps: int, options: dict[str, Any] | None
                 ) -> tuple[float, float, float]:
    """Median and p99 [us] of CorridorEnv.step driving ahead (resets not timed), and the
    median in the thread's CPU time."""
    env = CorridorEnv(scenario=scenario)
    env.reset(seed=0, options=options)
    drive = np.array([0.5, 0.5], dtype=np.float32)
    times, cpu = [], []
    while len(times) < reps:
        c0, t0 = time.thread_time(), time.perf_counter()
        _, _, terminated, truncated, _ = env.step(drive)
        times.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        if terminated or truncated:
            env.reset(options=options)
    t = np.array(times[5:]) * 1e6
    return float(np.median(t)), float(np.percentile(t, 99)), float(np.median(cpu[5:])) * 1e6


def _numpy_cpu_us(reps: int) -> float:
    """The numpy reference scan's median in the thread's CPU time [us]."""
    world = World(box_corridor(20))
    laser = SimulatedLMS200(LMS200Config())
    sensor = laser.sensor_pose(Pose2D(10.0, 0.0, 0.3))
    angles = laser.geometry.angles + sensor.theta
    cpu = []
    for _ in range(reps):
        c0 = time.thread_time()
        numpy_all_pairs(world.segments, sensor.x, sensor.y, angles, 82.82)
        cpu.append(time.thread_time() - c0)
    return float(np.median(cpu)) * 1e6


def _env_rows(reps: int, numpy20: float) -> list[dict[str, Any]]:
    straight, straight99, straight_cpu = _env_step_us(
        "straight", reps, {"start": (2.0, 0.0, 0.0), "goal": (28.0, 0.0)})
    uni, uni99, uni_cpu = _env_step_us("university", reps, None)
    numpy_cpu = _numpy_cpu_us(max(reps // 10, 20))
    return [
        {**_row("env.step (physics + scan + odometry), straight", straight, straight99,
                numpy20, f"<= {ENV_STEP_GOAL}x the numpy scan",
                meets=straight <= ENV_STEP_GOAL * numpy20),
         "note": f"CPU-time medians (thread time, not inflated by a busy machine's scheduler): "
                 f"numpy scan {numpy_cpu:.1f} us, env.step straight {straight_cpu:.1f} us "
                 f"({straight_cpu / numpy_cpu:.2f}x the numpy scan), university {uni_cpu:.1f} us "
                 f"({uni_cpu / straight_cpu:.2f}x straight)"},
        {**_row("env.step, university, people included", uni, uni99, numpy20,
                f"<= {UNIVERSITY_GOAL}x straight", meets=uni <= UNIVERSITY_GOAL * straight),
         "note": f"env.step university / straight: {uni / straight:.2f}x "
                 f"(target <= {UNIVERSITY_GOAL}x)"},
    ]


def _vector_rows(steps: int, numpy20: float) -> list[dict[str, Any]]:
    """Robot-steps per second of the vector env from the median step (as every figure
    here), and in the note the whole run's mean over every step (autoresets and the steps
    that draw ahead included) in wall-clock and in the thread's CPU time, which a busy
    machine's scheduler does not inflate."""
    rows = []
    base = math.nan
    means = []
    for n in VECTOR_SIZES:
        venv = CorridorVectorEnv(n, scenario="straight")
        venv.reset(seed=0)
        actions = np.random.default_rng(1).uniform(0.2, 1.0, (steps + 5, n, 2))
        for a in actions[:5]:
            venv.step(a)
        per = np.empty(steps)
        cpu = 0.0
        for k, a in enumerate(actions[5:]):
            c0, t0 = time.thread_time(), time.perf_counter()
            venv.step(a)
            per[k] = time.perf_counter() - t0
            cpu += time.thread_time() - c0
        rate = n / float(np.median(per))
        means.append(f"{n}: {n * steps / float(per.sum()):,.0f} wall, {n * steps / cpu:,.0f} CPU")
        per_scan = rate * numpy20 * 1e-6
        if n == VECTOR_SIZES[0]:
            base = rate
            target = f">= {VECTOR_GOAL:.0f} robot-steps per numpy scan"
            meets = per_scan >= VECTOR_GOAL
        else:
            target = f"rate >= {RATE_TOLERANCE:.0%} of {VECTOR_SIZES[0]} robots'"
            meets = rate >= RATE_TOLERANCE * base
        rows.append(_row(f"vector env, {n} robots (autoresets included)", rate,
                         n / float(np.percentile(per, 99)), numpy20, target,
                         unit="robot-steps/s", meets=meets))
    rows[-1]["note"] = ("vector env mean robot-steps/s over all steps (autoresets included): "
                        + "; ".join(means))
    return rows


def _scan_pair() -> tuple[Scan, Scan, Pose2D]:
    """Two 181-beam scans of the straight corridor, 0.1 m and 0.02 rad apart."""
    world = World(scenarios.load("straight"))
    laser = SimulatedLMS200()
    generator = np.random.default_rng(7)
    a, b = Pose2D(8.0, 0.1, 0.0), Pose2D(8.1, 0.1, 0.02)
    return (laser.measure(world, a, 0.0, generator), laser.measure(world, b, 0.1, generator),
            b.relative_to(a))


_LOCALIZER_US = {"split_merge": 500.0, "wall_distance": 500.0, "ransac_ga": 2000.0, "icp": 300.0,
                 "icp_graph": 2000.0}


def _method_rows(reps: int, numpy20: float) -> tuple[list[dict[str, Any]], list[str]]:
    rows: list[dict[str, Any]] = []
    notes: list[str] = []
    first, second, odom = _scan_pair()
    try:
        import localizers

        names = localizers.available()
    except Exception as exc:  # noqa: BLE001 - report whatever keeps a package from loading
        names = []
        notes.append(f"localizers not timed: {type(exc).__name__}: {exc}")
    for name in names:
        try:
            loc = localizers.make(name)
            loc.reset(first, pose=Pose2D())
            # back and forth between the two scans, so every update has real work to do
            pairs = itertools.cycle(((second, odom), (first, odom.inverse())))

            def update(loc=loc, pairs=pairs) -> None:
                scan, delta = next(pairs)
                loc.update(scan, odom=delta)

            med, p99 = median_us(update, max(reps // 10, 10))
            limit = _LOCALIZER_US.get(name)
            rows.append(_row(f"localizer {name}: update (181 beams)", med, p99, numpy20,
                             f"<= {limit:.0f} us" if limit else "p99 <= 13300 us",
                             meets=med <= limit if limit else p99 <= 13300.0))
        except Exception as exc:  # noqa: BLE001
            notes.append(f"localizer {name} not timed: {type(exc).__name__}: {exc}")
    try:
        import planners

        planner = planners.make("potential_field")
        planner.reset(goal=(28.0, 0.1))
        pose = Pose2D(8.0, 0.1, 0.0)
        med, p99 = median_us(lambda: planner.plan(pose, first), reps)
        rows.append(_row("planner potential_field: plan step", med, p99, numpy20, "<= 20 us",
                         meets=med <= 20.0))
    except Exception as exc:  # noqa: BLE001
        notes.append(f"potential_field planner not timed: {type(exc).__name__}: {exc}")
    return rows, notes


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:,.1f}" if abs(value) >= 10 else f"{value:.2f}"
    return str(value)


def run(args: argparse.Namespace) -> int:
    if getattr(args, "check", None) is not None:
        raise ValueError("speed: --check does not apply (timings are not reproducible records)")
    reps = 300 if args.quick else 3000
    out = Path(args.out)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    print(f"speed ({'quick' if args.quick else 'full'} run); load average {load[0]:.2f} "
          f"{load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs: figures on a busy machine "
          "are noisy, the targets are ratios to the numpy scan of this run")
    scan_rows, numpy20 = _scan_rows(reps)
    rows = scan_rows + _env_rows(reps, numpy20) + _vector_rows(40 if args.quick else 200, numpy20)
    method_rows, notes = _method_rows(reps, numpy20)
    rows += method_rows
    columns = [Column("what", "what"), Column("median", "median", _fmt),
               Column("p99", "p99", _fmt), Column("unit", "unit"),
               Column("vs numpy scan", "vs_numpy"), Column("target", "target"),
               Column("meets", "meets")]
    print(format_table(rows, columns, title="speed (numpy all-pairs 181-beam scan, 20 "
                                             f"segments: {numpy20:.1f} us in this run)"))
    for row in rows:
        if row.get("note"):
            print(f"note: {row['note']}")
    for note in notes:
        print(f"note: {note}")
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "speed.json", {"load_average": list(load), "rows": rows,
                                           "notes": notes, "quick": bool(args.quick)})
    print(f"wrote {out / 'speed.json'}")
    return 0
